"""The compiled code on the host: calls into the generated library and its stepping
loop (``compiled``), and the firmware step bound through ctypes (``firmware``)."""
