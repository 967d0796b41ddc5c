"""K = C_r Hᵀ S instead of C_r Hᵀ S⁻¹."""
MUTANT = {"function": "pose_update", "expect": "instead of S⁻¹"}


def pose_update(x_r, C_r, nu, S, H):
    K = C_r @ H.T @ S
    return x_r + K @ nu, C_r - K @ H @ C_r
