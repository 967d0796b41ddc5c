"""S inverted block by block (one 2×2 block per pairing), ignoring the blocks' coupling."""
import numpy as np

MUTANT = {"function": "stack_update", "expect": "whole stacked S"}


def stack_update(x, C, nu, R, H):
    S = H @ C @ H.T + R
    Si = np.zeros_like(S)
    for b in range(0, len(nu), 2):
        Si[b:b + 2, b:b + 2] = np.linalg.inv(S[b:b + 2, b:b + 2])
    K = C @ H.T @ Si
    return x + K @ nu, C - K @ H @ C
