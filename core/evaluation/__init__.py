"""How well the fill methods do on real takes: four protocols and a renderer.

- ``placements``: the protocol (docs/design.md#evaluation-protocol), known samples removed at seeded placements and compared
  (``evaluate``; also the gait_pig marker set, ``gait``);
- ``masks``: real occlusion masks laid over complete takes (``evaluate_masks``);
- ``real_gaps``: real gaps, no ground truth: rigid-pair distances kept (``evaluate_real``);
- ``gait``: the Plug-in-Gait trials the protocol runs on as a second marker set (``load_gait``);
- ``render``: the results as markdown tables;
- ``common``: the takes, the data folders beside the checkout, scores and leave-one-out priors.

``python -m core evaluate`` runs them (``core.cli.evaluate``).
"""
from .common import (CHECKOUT, DEFAULT_FOLDER, DEFAULT_RATE, METHOD_ORDER, USES_PRIOR, BesideCheckout, Cell,
                     check_methods, data_path, leave_one_out_priors, load_takes, ordered_methods, resample,
                     resample_note, restrict, score_mask, take_name)
from .gait import (GAIT_FOLDER, GAIT_LENGTHS, GAIT_LIMBS, GAIT_METHODS, GAIT_OUTPUT_GROUPS, gait_markers, load_gait,
                   majority_markers, subject_of)
from .masks import DEFAULT_MASKS, MASK_FOLDER, evaluate_masks, fit_mask, lay_mask, mask_by_label, masked
from .placements import (DEFAULT_LENGTHS, MARGIN_SECONDS, SCENARIO_NAMES, Placement, Protocol, evaluate,
                         make_placements, punch, score, spread_choice, valid_starts)
from .real_gaps import REAL_GAPS_FOLDER, RIGID_STD_MM, SHORT_GAP_SECONDS, evaluate_real, plausibility
from .render import markdown_table, mask_table, plausibility_table, timing_table

__all__ = [
    "BesideCheckout", "CHECKOUT", "Cell", "DEFAULT_FOLDER", "DEFAULT_LENGTHS", "DEFAULT_MASKS",
    "DEFAULT_RATE", "GAIT_FOLDER", "GAIT_LENGTHS", "GAIT_LIMBS", "GAIT_METHODS", "GAIT_OUTPUT_GROUPS",
    "MARGIN_SECONDS", "MASK_FOLDER", "METHOD_ORDER", "Placement", "Protocol", "REAL_GAPS_FOLDER",
    "RIGID_STD_MM", "SCENARIO_NAMES", "SHORT_GAP_SECONDS", "USES_PRIOR", "check_methods", "data_path",
    "evaluate", "evaluate_masks", "evaluate_real", "fit_mask", "gait_markers", "lay_mask",
    "leave_one_out_priors", "load_gait", "load_takes", "majority_markers", "make_placements",
    "markdown_table", "mask_by_label", "mask_table", "masked", "ordered_methods", "plausibility",
    "plausibility_table", "punch", "resample", "resample_note", "restrict", "score", "score_mask",
    "spread_choice", "subject_of", "take_name", "timing_table", "valid_starts",
]
