"""bridgestat.validation: theory against simulation, the paper's figures and table, the CLI.

Public API (explicit re-exports only).
"""

# --- estimators, figures, report, reproduce (issue 7) ---
