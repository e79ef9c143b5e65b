placement: none
