"""Per-technique weights: parsed from text or a file; a file that does not fit is named with the line at
fault, never with what it holds (a refusal goes back to whoever set the parameter)."""
from __future__ import annotations

import pytest

from vpr_voter.voting.weights import parse_weights

SECRETS = ("hunter2", "db_password", "hog")


def test_text_and_files_give_the_weights(tmp_path):
    assert parse_weights("hog=1.5, sad=0.5") == {"hog": 1.5, "sad": 0.5}
    assert parse_weights("") == {}
    (tmp_path / "w.yaml").write_text("weights:\n  hog: 1.5\n  sad: 2\n")
    (tmp_path / "w.json").write_text('{"hog": 0.5}')
    assert parse_weights(str(tmp_path / "w.yaml")) == {"hog": 1.5, "sad": 2.0}
    assert parse_weights(str(tmp_path / "w.json")) == {"hog": 0.5}


@pytest.mark.parametrize("text, where", [
    ("db_password: hunter2-SECRET\n", "line 1"),
    ("sad: 1.5\ndb_password: hunter2-SECRET\n", "line 2"),
    ("weights:\n  sad: 1\n  db_password: hunter2-SECRET\n", "line 3"),
    ("sad: 1\nhog: -1\n", "line 2"),
    ("sad: 1\nhog: .nan\n", "line 2"),
    ("a: [db_password\n  token: hunter2-SECRET\n", "line 2"),  # not YAML
    ("sad: 1\ndb_password: *hunter2\n", "line 2"),  # an undefined alias
    ("? [db_password, hunter2]\n: 1\n", "line 1"),  # a key that is not a technique's name
    ("- db_password\n- hunter2-SECRET\n", "must map technique names to weights"),
    ("sad: 1\ndb_password: {hunter2: 1}\n", "line 2"),
])
def test_a_refused_weights_file_names_the_file_and_line_never_its_keys_or_values(tmp_path, text, where):
    """Before: `weights:=secret.yaml` answered "weight of 'db_password' is not a number: 'hunter2-SECRET'", and
    a file that is not YAML raised yaml's error, which quotes the file's lines."""
    path = tmp_path / "secret.yaml"
    path.write_text(text)
    with pytest.raises(ValueError) as error:
        parse_weights(str(path))
    message = str(error.value)
    assert str(path) in message and where in message and "\n" not in message, message
    assert not any(secret in message for secret in SECRETS), message


def test_an_unreadable_weights_file_is_named(tmp_path):
    binary = tmp_path / "binary.json"
    binary.write_bytes(b"\xff\xfehunter2")
    with pytest.raises(ValueError, match="binary.json is not UTF-8 text") as error:
        parse_weights(str(binary))
    assert "hunter2" not in str(error.value)
    with pytest.raises(ValueError, match="does not exist"):
        parse_weights(str(tmp_path / "missing.yaml"))
