"""Bounds: the Lyapunov functions of the proofs along runs, the model facts, the error dynamics,
the ideal network, the a-priori UUB constants, the tightened bound and the a-posteriori
certificate.
"""
