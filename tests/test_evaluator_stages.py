"""The evaluator's stage sections in summary.md read the stage's settings as `SequenceSettings` does:
a setting the report does not name is the stage's default, and the hmm's steps are `hmm_steps()`'s."""
from __future__ import annotations

import dataclasses

from vpr_voter.evaluation.stages import markdown
from vpr_voter.stages.sequence import SequenceSettings


def sequence_section(settings: dict) -> str:
    report = {"sequence": {"settings": settings, "by_k": {}, "sweep": {"lengths": [], "by_k": {}}}}
    return markdown(report)[0]


def test_the_hmm_section_names_its_settings_and_hmm_steps_centre():
    settings = SequenceSettings("hmm", velocity_min=1.6, velocity_max=2.6, hmm_band=2, hmm_floor=2.5)
    least, largest = settings.hmm_steps()
    assert (least, largest) == (0, 4)
    assert sequence_section(dataclasses.asdict(settings)) == \
        "## Sequence stage (hmm, band +-2, floor 2.5, steps centred on 2 place(s) per frame)"


def test_a_setting_the_report_lacks_is_the_stages_default():
    # a report's settings without hmm_floor (written before the stage had it) read the default (1.0), not 0.1
    settings = dataclasses.asdict(SequenceSettings("hmm"))
    del settings["hmm_floor"]
    assert f"floor {SequenceSettings().hmm_floor:g}," in sequence_section(settings)
    path = dataclasses.asdict(SequenceSettings("path", 7))
    del path["velocity_steps"]
    assert sequence_section(path) == (f"## Sequence stage (path, L = 7, velocities 0.8..1.2 in "
                                      f"{SequenceSettings().velocity_steps} steps)")
