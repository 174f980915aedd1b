"""The paper's experiments (section 5) on the simulated unit: ``python -m experiments``.

``cells`` says what each table entry runs, ``runner`` runs passes on virtual time in worker
processes, ``report`` writes the tables and figures, ``tracking`` the tracking-error passes.
"""
