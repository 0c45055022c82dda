"""Campaigns: many randomized closed-loop trials, their results table and report.

plan draws each trial from (seed, index); objects generates the trial's object as an SDF;
run_spec runs one trial in Drake and makes its row; engine runs the trials on a local
process pool or on Ray; store keeps the rows (Parquet, resumable); report writes report.md.
`tipdrake campaign` (tipdrake.commands.campaign) ties them together.
"""
