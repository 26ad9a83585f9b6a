"""The parameter tables: one table per node drives declaration, validation, --help and the README."""
import pytest

from vpr_msgs_py.parameters import Param, ParameterError, check, help_text, markdown_table, refusal
from vpr_technique_nodes.registry import TECHNIQUES
from vpr_technique_nodes.technique_interface import COMMON_PARAMETERS, own_parameters, technique_parameters
from vpr_voter.node.interface import VOTER_PARAMETERS


def test_values_are_checked_against_type_range_choices_and_validator():
    top_k = Param("top_k", 10, "ids", minimum=0, maximum=100)
    assert check(top_k, 5) == 5
    with pytest.raises(ParameterError, match=r"parameter top_k must be an integer in \[0, 100\], got -3"):
        check(top_k, -3)
    with pytest.raises(ParameterError, match="must be an integer"):
        check(top_k, "ten")
    timeout = Param("timeout", 0.5, "s", minimum=0.0)
    assert check(timeout, 1) == 1.0 and isinstance(check(timeout, 1), float)  # -p timeout:=1 is fine
    qos = Param("image_qos", "sensor_data", "qos", choices=("sensor_data", "reliable"))
    with pytest.raises(ParameterError, match="one of sensor_data, reliable, got 'fast'"):
        check(qos, "fast")
    voters = Param("voters", (), "who")
    assert check(voters, None) == [] and check(voters, ["hog", "", "sad"]) == ["hog", "sad"]
    rule = next(p for p in VOTER_PARAMETERS if p.name == "rule")
    with pytest.raises(ParameterError, match="unknown voting rule 'nope'; valid rules: plurality"):
        check(rule, "nope")


def test_when_a_change_takes_effect_decides_its_refusal():
    assert refusal(Param("rule", "x", "", when="run"), configured=True) is None
    assert "read at configure" in refusal(Param("reference", "", "", when="configure"), configured=True)
    assert refusal(Param("reference", "", "", when="configure"), configured=False) is None
    assert "read only" in refusal(Param("autostart", True, "", when="start"), configured=False)


def test_every_default_passes_its_own_check_and_help_lists_every_parameter():
    for table in (VOTER_PARAMETERS, technique_parameters("hog"), technique_parameters("precomputed")):
        for p in table:
            check(p, list(p.default) if p.kind == "str_list" else p.default)
        text = help_text(table)
        assert all(f"  {p.name} " in text for p in table)
        assert markdown_table(table).count("\n") == len(table) + 1
    names = [p.name for p in COMMON_PARAMETERS]
    assert len(names) == len(set(names))
    assert {"size", "block"} <= {p.name for p in technique_parameters("hog")} - set(names)


def test_the_file_and_folder_parameters_are_marked_as_paths():
    """What a graph config resolves against its folder (vpr_voter.graph.config): these, no other string."""
    assert {p.name for p in VOTER_PARAMETERS if p.path} == {"weights", "reference", "calibration", "record"}
    assert {p.name for p in COMMON_PARAMETERS if p.path} == {"reference", "cache_dir"}
    assert {p.name for t in TECHNIQUES for p in own_parameters(t) if p.path} == {"matrix_path", "weights",
                                                                                 "vocabulary", "model"}
