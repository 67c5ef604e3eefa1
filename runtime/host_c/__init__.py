"""The generated C library on the host through ctypes, and software-in-the-loop."""
