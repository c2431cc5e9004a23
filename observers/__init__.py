"""State estimation for Lur'e systems with maximal monotone nonlinearities (SPR observers)."""
