# no feature cache: the backbone runs on every view online
defaults: [auto, _self_]
mode: "off"
