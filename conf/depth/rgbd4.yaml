# four channels; the first convolution is widened, its depth filter the mean of the RGB filters
placement: rgbd4
