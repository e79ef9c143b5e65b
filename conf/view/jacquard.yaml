# Jacquard's 1024 x 1024 images: the view shows the whole image around its centre (data=jacquard picks
# it). A tighter view (e.g. view.crop_size=600 view.crop_center=gt) shows the object larger.
defaults: [default, _self_]
crop_size: 1024
