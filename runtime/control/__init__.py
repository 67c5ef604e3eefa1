"""The controllers behind one interface: the generated ones and the LQR baseline."""
