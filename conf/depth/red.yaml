placement: red
