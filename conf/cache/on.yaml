# the feature cache, and an error where it cannot apply
defaults: [auto, _self_]
mode: "on"
