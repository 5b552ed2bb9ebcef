"""bridgestat.theory: the stochastic model of bridge orientation (Mehta, Barker & Luck 2004).

Public API (explicit re-exports only; see each module for the equation it implements).
"""

# --- closed forms, symbolic derivations, exact moments (issue 2) ---

# --- SDE integration and predicted distributions (issue 3) ---
