"""Learned coordination strategies (issue 29): policies trained through the deterministic
mean-field dynamics with JAX; layer: beside coordinator/, imports game/ only."""
