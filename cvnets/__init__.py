"""cvnets: train, evaluate and ship vision models from procedurally generated data.

Importing the package is cheap and torch-free, so `cvnets.runtime` works where torch is absent.
"""

__version__ = "0.1.0"
