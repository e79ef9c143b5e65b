placement: only
