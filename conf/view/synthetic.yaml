# The embedded synthetic set's 640 x 480 frames (data=synthetic picks it): its objects stand within +-94 px of
# the frame's centre (src/data/synthetic/plan.py, PLACEMENT_HALF_RANGE), so the view shows 400 px around it;
# a rectangle's opening is then as large against the crop as on real Cornell's 224 crops (about 0.15 of it).
defaults: [default, _self_]
crop_size: 400
