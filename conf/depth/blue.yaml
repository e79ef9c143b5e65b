# the paper: depth replaces the blue channel
placement: blue
