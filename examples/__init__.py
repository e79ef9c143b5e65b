"""Examples of extending rectgrasp from outside ``src/`` (see ``my_lab_dataset.py``)."""
