"""The exception raised by vpr_msgs_py."""


class InvalidBallotError(ValueError):
    """A ballot breaks the Ballot.msg contract; the message names the rule it breaks."""
