from plans_py.dsl.vocab import KAREL, VIZDOOM, vocabulary


def test_karel_vocabulary_matches_benchmark_table():
    assert KAREL.num_tokens == 50
    expected = {0: "DEF", 3: "m)", 4: "move", 5: "turnRight", 6: "turnLeft", 11: "R=0", 30: "R=19", 31: "REPEAT",
                38: "IF", 39: "IFELSE", 40: "ELSE", 41: "frontIsClear", 45: "noMarkersPresent", 46: "not",
                47: "w(", 48: "w)", 49: "WHILE"}
    for index, token in expected.items():
        assert KAREL.tokens[index] == token


def test_karel_action_order_differs_from_token_order():
    assert KAREL.actions == ("move", "turnLeft", "turnRight", "pickMarker", "putMarker")
    assert KAREL.token_index["turnRight"] < KAREL.token_index["turnLeft"]
    assert KAREL.end_action == 5


def test_vizdoom_vocabulary_matches_benchmark_table():
    assert VIZDOOM.num_tokens == 42
    assert VIZDOOM.tokens[12] == "R=2" and VIZDOOM.tokens[16] == "R=6"
    assert VIZDOOM.tokens[27] == "MOVE_FORWARD" and VIZDOOM.tokens[41] == "MyAmmo"
    assert VIZDOOM.num_actions == 11 and "SELECT_WEAPON2" not in VIZDOOM.actions
    assert VIZDOOM.perception_names[0] == "ISTHERE Demon"
    assert VIZDOOM.perception_names[5] == "INTARGET Revenant"


def test_unknown_environment_names_the_known_ones():
    import pytest

    with pytest.raises(ValueError, match="karel"):
        vocabulary("minecraft")
