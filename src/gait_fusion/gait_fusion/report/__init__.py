"""The clinical gait report: gait phases, trial statistics and symmetry, the
output tables and their schema, report.html and its figures, agreement with a
reference (bias, RMSE, ICC(2,1))."""

from gait_fusion.report.agreement import Agreement, agreement, icc_2_1, mean_squares
from gait_fusion.report.build import Truth, load_truth, write_report
from gait_fusion.report.phases import PERCENT_KEYS, PHASE_KEYS, Phases, gait_phases
from gait_fusion.report.statistics import PARAMETERS, describe, symmetry, trial_statistics
from gait_fusion.report.steptable import StepTable, step_table
from gait_fusion.report.tables import Session, read_csv, session, summary_document, write_tables

__all__ = ["Agreement", "agreement", "icc_2_1", "mean_squares", "Truth", "load_truth", "write_report",
           "PERCENT_KEYS", "PHASE_KEYS", "Phases", "gait_phases", "PARAMETERS", "describe", "symmetry",
           "trial_statistics", "StepTable", "step_table", "Session", "read_csv", "session", "summary_document",
           "write_tables"]
