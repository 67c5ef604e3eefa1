"""sbtwr runtime: loads what `make derive` generated and simulates the closed loop.

The runtime never imports SymPy; it reads ``generated/`` (CasADi functions, JSON layouts and the
generated C) and nothing else from the derivation.
"""
