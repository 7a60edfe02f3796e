"""The controller design and law: synthesis model, LMIs, analysis, gain tables, scheduling, closed loop."""
