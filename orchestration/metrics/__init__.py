"""What is read off a run: per-shift metrics over the shift window (``shift``), ISO 2631-1
comfort figures (``comfort``), the energy-account check (``energy_check``), and the exact
figures recovered by replaying the project's cores on the recorded inputs (``replay``)."""
