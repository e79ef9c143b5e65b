placement: green
