"""Examples a researcher can copy: a control law of one's own (``my_law``)."""
