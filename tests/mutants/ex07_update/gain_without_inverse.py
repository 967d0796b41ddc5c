"""K = C Hᵀ S: the innovation covariance multiplied instead of inverted."""

MUTANT = {"function": "stack_update", "expect": "instead of S⁻¹"}


def stack_update(x, C, nu, R, H):
    S = H @ C @ H.T + R
    K = C @ H.T @ S
    return x + K @ nu, C - K @ H @ C
