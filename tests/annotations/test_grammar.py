"""The command grammar: every action structure in both releases, the normaliser, precise problems."""

from __future__ import annotations

from pathlib import Path

import pytest

from rsdata.annotations.grammar import (
    Command,
    analyze_command,
    check_commands,
    check_manipulator,
    load_grammar,
    normalize,
    parse_command,
    render,
)
from rsdata.annotations.records import Problem
from rsdata.annotations.rs_rgbd import episode_manipulator, parse_rs_rgbd, parse_rs_rgbd_text
from rsdata.ontology.vocabulary import Vocabulary

# The vocabulary table of RS-RGBD-VOCABULARY.md (token2tag.py, release V2), entities split into
# containers (object) and pourable contents (fluid); V1 manipulator names as aliases.
OBJECTS = [
    "blender_cup",
    "centric_bowl",
    "centric_mug",
    "cereal_box",
    "glass_cup",
    "glass_mug",
    "glass_water_kettle",
    "hard_bottle",
    "hard_water_kettle",
    "iron_pan",
    "iron_pot",
    "milk_can",
    "oil_bottle",
    "paper_cup",
    "pasta_box",
    "plastic_bottle",
    "rice_bag",
]
FLUIDS = [
    "beverage",
    "cereal_flake",
    "cold_milk",
    "cold_oil",
    "cold_water",
    "hot_milk",
    "hot_water",
    "pasta",
    "rice",
]
WORDS = {
    **dict.fromkeys(OBJECTS, "object"),
    **dict.fromkeys(FLUIDS, "fluid"),
    "human": "manipulator",
    "wam": "manipulator",
    **dict.fromkeys(["move", "grasp", "hold", "pour", "release"], "action"),
    **dict.fromkeys(["from", "to", "with"], "relation"),
    "empty": "null",
    "none": "null",
}
VOCAB = Vocabulary(words=WORDS, aliases={"wamarm": "wam", "humanhand": "human"})

V1_EXAMPLES = [
    "none",
    "wamarm empty_move",
    "wamarm hold milk_can",
    "wamarm pour cold_milk from milk_can to centric_mug",
    "humanhand grasp plastic_bottle",
    "humanhand pour cold_water from plastic_bottle to centric_mug",
]


def problems(text: str, vocab: Vocabulary = VOCAB) -> list[Problem]:
    result = parse_command(text, vocab)
    assert isinstance(result, list), f"{text!r} parsed: {result}"
    return result


def only(text: str, vocab: Vocabulary = VOCAB) -> Problem:
    found = problems(text, vocab)
    assert len(found) == 1, found
    return found[0]


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("wam grasp plastic_bottle", Command("wam", "grasp", {"object": "plastic_bottle"}, "v2")),
        ("humanhand hold milk_can", Command("human", "hold", {"object": "milk_can"}, "v1")),
        ("wamarm release glass_cup", Command("wam", "release", {"object": "glass_cup"}, "v1")),
        (
            "human pour cold_water from plastic_bottle to centric_mug",
            Command(
                "human",
                "pour",
                {"fluid": "cold_water", "source": "plastic_bottle", "target": "centric_mug"},
                "v2",
            ),
        ),
        (
            "wamarm pour cold_milk from milk_can to centric_mug",
            Command(
                "wam", "pour", {"fluid": "cold_milk", "source": "milk_can", "target": "centric_mug"}, "v1"
            ),
        ),
        ("wamarm empty_move", Command("wam", "empty_move", {}, "v1")),
        ("wam move empty", Command("wam", "move", {"object": "empty"}, "v2")),
        (
            "wam hold plastic_bottle with water",
            Command("wam", "hold", {"object": "plastic_bottle", "with": "water"}, "v2"),
        ),
        (
            "human grasp glass_cup with hot_milk",
            Command("human", "grasp", {"object": "glass_cup", "with": "hot_milk"}, "v2"),
        ),
        ("none", Command("", "none", {}, "any")),
    ],
)
def test_every_action_structure_parses(text: str, expected: Command) -> None:
    assert parse_command(text, VOCAB) == expected
    assert render(expected) == text


def test_grammar_is_data() -> None:
    g = load_grammar()
    assert [s.category for s in g.actions["pour"].slots] == ["fluid", "object", "object"]
    assert [s.marker for s in g.actions["pour"].slots] == [None, "from", "to"]
    assert g.actions["empty_move"].slots == ()
    assert g.modifiers["with"].category == "fluid"


def test_point_and_intend_only_when_the_vocabulary_names_them() -> None:
    assert only("human point centric_mug").check == "unknown-word"
    with_point = Vocabulary(words={**WORDS, "point": "action", "intend": "action"}, aliases=VOCAB.aliases)
    assert parse_command("human point centric_mug", with_point) == Command(
        "human", "point", {"object": "centric_mug"}, "v2"
    )
    assert parse_command("wamarm intend glass_cup", with_point) == Command(
        "wam", "intend", {"object": "glass_cup"}, "v1"
    )


@pytest.mark.parametrize("text", V1_EXAMPLES)
def test_normaliser_round_trips_the_v1_examples(text: str) -> None:
    v2 = normalize(text, "v2", VOCAB)
    assert normalize(v2, "v1", VOCAB) == text
    assert not isinstance(parse_command(v2, VOCAB), list)
    assert not isinstance(parse_command(text, VOCAB), list)


def test_normaliser_follows_the_original_v2_to_v1_mapping() -> None:
    assert normalize("wam move empty", "v1") == "wamarm empty_move"
    assert normalize("wam hold plastic_bottle with water", "v1") == "wamarm hold plastic_bottle"
    assert normalize("human pour water from plastic_bottle to glass_cup", "v1") == (
        "humanhand pour cold_water from plastic_bottle to glass_cup"
    )
    assert (
        normalize("wam pour milk from milk_can to centric_mug", "v1")
        == "wamarm pour cold_milk from milk_can to centric_mug"
    )
    assert normalize("wamarm empty_move", "v2") == "wam move empty"
    assert normalize("humanhand pour cold_water from plastic_bottle to centric_mug", "v2") == (
        "human pour cold_water from plastic_bottle to centric_mug"
    )
    assert normalize("none", "v1") == normalize("none", "v2") == "none"


def test_render_converts_between_releases() -> None:
    command = parse_command("wam hold plastic_bottle with water", VOCAB)
    assert isinstance(command, Command)
    assert render(command, "v1") == "wamarm hold plastic_bottle"
    assert render(Command("wam", "empty_move", {}, "v1"), "v2") == "wam move empty"


def test_bare_v2_fluids_without_a_vocabulary_entry_fall_back_to_the_v1_word() -> None:
    assert "water" not in VOCAB
    assert parse_command("wam hold plastic_bottle with milk", VOCAB) == Command(
        "wam", "hold", {"object": "plastic_bottle", "with": "milk"}, "v2"
    )


def test_unknown_word_names_the_closest_known_word() -> None:
    p = only("wam grasp plastc_bottle")
    assert (p.check, p.token, p.column, p.hint) == ("unknown-word", 2, 10, "did you mean `plastic_bottle`?")
    assert only("wamarm empty_mov").hint == "did you mean `empty_move`?"
    assert only("wam pur cold_water from plastic_bottle to centric_mug").hint == "did you mean `pour`?"


def test_wrong_argument_order() -> None:
    p = only("wam pour from plastic_bottle cold_water to centric_mug")
    assert (p.check, p.token) == ("argument-order", 2)
    assert p.hint == "write `wam pour cold_water from plastic_bottle to centric_mug`"
    p = only("human pour cold_water to centric_mug from plastic_bottle")
    assert (p.check, p.token, p.hint) == (
        "argument-order",
        3,
        "write `human pour cold_water from plastic_bottle to centric_mug`",
    )


def test_missing_and_extra_arguments() -> None:
    p = only("wam pour cold_water from plastic_bottle")
    assert (p.check, p.token) == ("missing-argument", 5)
    assert "to <object>" in p.message
    assert [(p.check, p.token) for p in problems("wam grasp")] == [("missing-argument", 2)]
    p = only("wam grasp plastic_bottle centric_mug")
    assert (p.check, p.token) == ("extra-argument", 3)
    assert only("wam pour cold_water from plastic_bottle to centric_mug with water").check == "extra-argument"
    p = only("wam pour cold_water from plastic_bottle to")
    assert (p.check, p.token) == ("dangling-marker", 6)
    assert only("wam").check == "missing-action"


def test_wrong_category_in_a_slot() -> None:
    p = only("wam grasp cold_water")
    assert (p.check, p.token) == ("wrong-category", 2)
    assert "expects an object" in p.message
    swapped = problems("wam pour plastic_bottle from cold_water to centric_mug")
    assert [(p.check, p.token) for p in swapped] == [("wrong-category", 2), ("wrong-category", 4)]
    assert swapped[0].hint == "swap `plastic_bottle` and `cold_water`?"
    assert only("wam move plastic_bottle").check == "wrong-category"
    p = only("wam hold plastic_bottle with glass_cup")
    assert (p.check, p.token, p.hint) == ("wrong-category", 4, "`with <fluid>`")


def test_manipulator_must_come_first() -> None:
    p = only("pour wam cold_water from plastic_bottle to centric_mug")
    assert (p.check, p.token, p.column) == ("manipulator-position", 1, 5)
    assert p.hint == "write `wam pour cold_water from plastic_bottle to centric_mug`"
    assert only("grasp plastic_bottle").check == "missing-manipulator"
    p = only("wam plastic_bottle grasp")
    assert (p.check, p.token) == ("action-position", 2)


def test_mixed_spellings_in_one_command() -> None:
    p = only("wamarm move empty")
    assert (p.check, p.token) == ("mixed-versions", 1)
    assert p.hint == "write `wamarm empty_move`"
    p = only("wam empty_move")
    assert (p.check, p.token, p.hint) == ("mixed-versions", 1, "write `wam move empty`")
    p = only("humanhand hold plastic_bottle with water")
    assert (p.check, p.token, p.hint) == ("mixed-versions", 3, "write `humanhand hold plastic_bottle`")


def test_none_and_empty_labels() -> None:
    assert parse_command("none", VOCAB) == Command("", "none")
    p = only("wam none")
    assert (p.check, p.token) == ("none-not-alone", 1)
    assert only("").check == "empty-label"
    assert only("   ").check == "empty-label"


def test_analyze_command_returns_the_command_and_problems_together() -> None:
    command, found = analyze_command("wam grasp plastic_bottle", VOCAB)
    assert command == Command("wam", "grasp", {"object": "plastic_bottle"}, "v2") and found == []
    command, found = analyze_command("wam grasp plastc_bottle", VOCAB)
    assert command is None and found[0].check == "unknown-word"


def test_check_manipulator_against_the_episode() -> None:
    command = parse_command("wam grasp plastic_bottle", VOCAB)
    assert isinstance(command, Command)
    assert check_manipulator(command, "wam") is None
    assert check_manipulator(command, "wamarm") is None
    p = check_manipulator(command, "human")
    assert p is not None and (p.check, p.token, p.hint) == (
        "wrong-manipulator",
        0,
        "write `human grasp plastic_bottle`",
    )
    v1 = parse_command("wamarm empty_move", VOCAB)
    assert isinstance(v1, Command)
    assert check_manipulator(v1, "humanhand").hint == "write `humanhand empty_move`"  # type: ignore[union-attr]
    assert check_manipulator(Command("", "none"), "human") is None
    assert episode_manipulator(WAM_EPISODE) == "wam"
    assert episode_manipulator("eval_human_grasp_pour") == "human"
    assert episode_manipulator("P03_cam01_P03_cereals") is None


def test_check_commands_reports_file_lines_and_one_release_per_file() -> None:
    text = (
        "0, 10\nwamarm empty_move\n\n"
        "11, 20\nwamarm grasp plastc_bottle\n\n"
        "21, 30\nwam hold plastic_bottle\n\n"
        "31, 40\nnone\n"
    )
    result = parse_rs_rgbd_text(text, "command.txt", "command", "ep")
    assert result.ok
    found = check_commands(result.segments, VOCAB)
    assert [(f.check, f.line, f.frame) for f in found] == [("unknown-word", 5, 11), ("mixed-versions", 8, 21)]
    assert found[0].hint == "did you mean `plastic_bottle`?"
    assert found[1].hint == "write `wamarm hold plastic_bottle`"
    assert all(f.episode == "ep" and f.file == "command.txt" for f in found)


WAM_EPISODE = "wam_grasp_pour/wam_unknown_water_plasticbottle1_glasscup3"

# name -> (semantics/command.txt content, [(check, line), ...]) for a wam episode
COMMAND_CORPUS: dict[str, tuple[str, list[tuple[str, int]]]] = {
    "clean_v1": ("0, 10\nnone\n\n11, 20\nwamarm empty_move\n\n21, 40\nwamarm grasp plastic_bottle\n", []),
    "clean_v2": ("0, 10\nwam move empty\n\n11, 20\nwam hold plastic_bottle with water\n", []),
    "unknown_word": ("0, 10\nnone\n\n11, 20\nwam grasp plastc_bottle\n", [("unknown-word", 5)]),
    "unknown_alternative": ("0, 10\nwam move empty, wam mvoe empty\n", [("unknown-word", 2)]),
    "argument_order": (
        (
            "0, 10\nnone\n\n11, 20\nwam grasp plastic_bottle\n\n"
            "21, 40\nwam pour from plastic_bottle cold_water to centric_mug\n"
        ),
        [("argument-order", 8)],
    ),
    "wrong_manipulator": (
        "0, 10\nwam move empty\n\n11, 20\nhuman grasp plastic_bottle\n",
        [("wrong-manipulator", 5)],
    ),
    "mixed_in_command": ("0, 10\nwamarm move empty\n", [("mixed-versions", 2)]),
    "mixed_in_file": (
        "0, 10\nwam move empty\n\n11, 20\nnone\n\n21, 30\nwamarm empty_move\n",
        [("mixed-versions", 8)],
    ),
    "wrong_category": (
        "0, 10\nwam pour glass_cup from plastic_bottle to centric_mug\n",
        [("wrong-category", 2)],
    ),
    "missing_argument": (
        "0, 10\nnone\n\n11, 20\nwam pour cold_water from plastic_bottle\n",
        [("missing-argument", 5)],
    ),
}


@pytest.mark.parametrize("name", sorted(COMMAND_CORPUS))
def test_command_file_corpus(tmp_path: Path, name: str) -> None:
    text, expected = COMMAND_CORPUS[name]
    path = tmp_path / WAM_EPISODE / "semantics" / "command.txt"
    path.parent.mkdir(parents=True)
    path.write_text(text, encoding="utf-8")
    parsed = parse_rs_rgbd(path, episode=WAM_EPISODE)
    assert parsed.findings == ()
    found = check_commands(parsed.segments, VOCAB, manipulator_of=episode_manipulator)
    assert [(f.check, f.line) for f in found] == expected
    assert all(f.file == str(path) and f.episode == WAM_EPISODE for f in found)
