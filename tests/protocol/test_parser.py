"""Lexing and parsing one line: headers, header paths, parameters, units, errors."""

from __future__ import annotations

import math

import pytest

from usmdrive.modes import Direction, Mode
from usmdrive.protocol import Command, CommandId, Limit, ScpiError, Vibrator, parse_line


def one(text: str) -> Command:
    items = parse_line(text)
    assert len(items) == 1, items
    assert isinstance(items[0], Command), items
    return items[0]


def error_codes(text: str) -> list[int]:
    return [i.code for i in parse_line(text) if isinstance(i, ScpiError)]


def ids(text: str) -> list[CommandId | int]:
    return [i.id if isinstance(i, Command) else i.code for i in parse_line(text)]


# --- mnemonics -----------------------------------------------------------------------


@pytest.mark.parametrize(
    "text", ["FREQ 47500", "FREQUENCY 47500", "frequency 47500", "FrEq 47500",
             "SOUR:FREQ 47500", "source:frequency 47500", ":SOUR:FREQ 47500", ":freq 47500"]
)
def test_short_long_any_case_and_optional_node(text: str) -> None:
    assert one(text) == Command(CommandId.FREQ, False, (47500.0,))


@pytest.mark.parametrize("text", ["FREQU 47500", "FRE 47500", "SOU:FREQ 47500", "FREQS 1"])
def test_forms_between_short_and_long_are_undefined(text: str) -> None:
    assert error_codes(text) == [-113]


@pytest.mark.parametrize(
    ("text", "cid"),
    [("SYST:ERR?", CommandId.SYST_ERR), ("SYSTEM:ERROR:NEXT?", CommandId.SYST_ERR),
     ("syst:err:next?", CommandId.SYST_ERR), ("SYST:ERR:COUN?", CommandId.SYST_ERR_COUN),
     ("SYST:ERR:ALL?", CommandId.SYST_ERR_ALL), ("OUTP?", CommandId.OUTP),
     ("OUTP:STAT?", CommandId.OUTP), ("OUTPUT:STATE?", CommandId.OUTP),
     ("OUTP:RAMP?", CommandId.OUTP_RAMP), ("MEAS:FREQ?", CommandId.MEAS_FREQ),
     ("FREQ?", CommandId.FREQ), ("*idn?", CommandId.IDN)],
)
def test_optional_trailing_nodes_and_siblings(text: str, cid: CommandId) -> None:
    assert one(text) == Command(cid, True)


# --- header paths ------------------------------------------------------------------


def test_relative_header_after_semicolon_uses_previous_node() -> None:
    assert ids("SOUR:FREQ 47000;PHAS 10") == [CommandId.FREQ, CommandId.PHAS]
    assert ids("MEAS:SPE?;TORQ?;POW?") == [CommandId.MEAS_SPE, CommandId.MEAS_TORQ,
                                          CommandId.MEAS_POW]
    assert ids("OUTP:RAMP 0.5;STAT ON") == [CommandId.OUTP_RAMP, CommandId.OUTP]
    assert ids("SYST:ERR:NEXT?;COUN?") == [CommandId.SYST_ERR, CommandId.SYST_ERR_COUN]


def test_relative_header_resolves_to_the_node_not_the_root() -> None:
    # After MEAS:..., FREQ? is MEAS:FREQ?, not the source frequency.
    assert ids("MEAS:SPE?;FREQ?") == [CommandId.MEAS_SPE, CommandId.MEAS_FREQ]
    assert ids("MEAS:SPE?;MODE?") == [CommandId.MEAS_SPE, -113]


def test_leading_colon_resets_to_root() -> None:
    assert ids("MEAS:SPE?;:FREQ?;:MODE?") == [CommandId.MEAS_SPE, CommandId.FREQ,
                                             CommandId.MODE]


def test_root_level_headers_chain_at_root() -> None:
    assert ids("FREQ 47000;VOLT 300;MODE DUAL;DIR REV") == [
        CommandId.FREQ, CommandId.VOLT, CommandId.MODE, CommandId.DIR]


def test_common_commands_do_not_change_the_path() -> None:
    assert ids("MEAS:SPE?;*OPC?;TORQ?") == [CommandId.MEAS_SPE, CommandId.OPC,
                                           CommandId.MEAS_TORQ]
    assert ids("*CLS;FREQ?") == [CommandId.CLS, CommandId.FREQ]


def test_undefined_header_leaves_the_path() -> None:
    assert ids("MEAS:SPE?;FOO?;TORQ?") == [CommandId.MEAS_SPE, -113, CommandId.MEAS_TORQ]


def test_valid_header_with_bad_value_still_sets_the_path() -> None:
    assert ids("SOUR:FREQ 1;PHAS 10") == [-222, CommandId.PHAS]


def test_each_line_starts_at_root() -> None:
    assert ids("MEAS:SPE?") == [CommandId.MEAS_SPE]
    assert ids("FREQ?") == [CommandId.FREQ]


# --- -410 query interrupted -------------------------------------------------------------


@pytest.mark.parametrize(
    ("text", "expected"),
    [("FREQ?*IDN?", [-410, CommandId.IDN]),
     ("MEAS:SPE?SYST:TIME?", [-410, CommandId.SYST_TIME]),
     ("FREQ?:MODE?", [-410, CommandId.MODE]),
     ("FREQ?MODE DUAL", [-410, CommandId.MODE]),
     ("*IDN?*IDN?*IDN?", [-410, -410, CommandId.IDN]),
     ("MEAS:SPE?;TORQ?POW?", [CommandId.MEAS_SPE, -410, CommandId.MEAS_POW])],
)
def test_query_cut_off_by_a_new_header(text: str, expected: list[object]) -> None:
    assert ids(text) == expected


def test_question_mark_followed_by_non_header_is_a_syntax_error() -> None:
    assert error_codes("FREQ?47500") == [-102]
    assert error_codes("FREQ??") == [-102]


# --- framing within a line ------------------------------------------------------------


def test_empty_and_blank_lines_do_nothing() -> None:
    assert parse_line("") == ()
    assert parse_line("  \t ") == ()


def test_trailing_semicolon_is_accepted() -> None:
    assert ids("FREQ?;") == [CommandId.FREQ]
    assert ids("FREQ?; ") == [CommandId.FREQ]


@pytest.mark.parametrize("text", ["FREQ?;;MODE?", ";FREQ?", ";"])
def test_empty_unit_is_a_syntax_error_and_the_rest_runs(text: str) -> None:
    assert -102 in error_codes(text)


def test_white_space_around_units_and_params() -> None:
    assert ids("  FREQ   47500 ;\tMODE\tDUAL  ") == [CommandId.FREQ, CommandId.MODE]


# --- header errors -----------------------------------------------------------------------


@pytest.mark.parametrize(
    "text",
    ["FREQ,47500", "FREQ::PHAS 1", "SYST:", ":", "*", "**IDN?", "*ID1?", "9FREQ 1",
     "FREQ*IDN?", "_FREQ?", "MEAS:*IDN?", "?", "FREQ\"a\"", "'abc'"],
)
def test_malformed_header_is_a_syntax_error(text: str) -> None:
    assert error_codes(text) == [-102]


@pytest.mark.parametrize("text", ["FREQ(1)", "FR&Q?", "[SOUR:]FREQ?", "FREQ 1/2", "FREQ! 1",
                                  "MODE ~"])
def test_character_outside_the_grammar_is_invalid(text: str) -> None:
    assert error_codes(text) == [-101]


def test_invalid_character_inside_a_string_is_only_a_type_error() -> None:
    assert error_codes("FREQ '1(2)'") == [-104]


def test_invalid_character_spoils_only_its_unit() -> None:
    assert ids("FREQ?;MO$E?;VOLT?") == [CommandId.FREQ, -101, CommandId.VOLT]


@pytest.mark.parametrize("text", ["FOO", "FOO?", "*FOO", "*XYZ?", "SYST:FOO?", "MEAS?",
                                  "SOUR?", "SOUR:MEAS:SPE?", "FREQ:FREQ?",
                                  "FREQUENCYFREQUENCY?"])
def test_unknown_header(text: str) -> None:
    assert error_codes(text) == [-113]


# --- forms and parameter counts -----------------------------------------------------------


@pytest.mark.parametrize("text", ["*RST?", "*CLS?", "SYST:STEP?", "*WAI?"])
def test_query_of_a_set_only_command(text: str) -> None:
    assert error_codes(text) == [-100]


@pytest.mark.parametrize("text", ["*IDN", "MEAS:SPE", "MEAS:SPE 3", "*ESR", "SYST:ERR",
                                  "SYST:TIME 1"])
def test_set_of_a_query_only_command(text: str) -> None:
    assert error_codes(text) == [-100]


@pytest.mark.parametrize("text", ["FREQ", "FREQ  ", "MODE", "SYST:POW", "OUTP", "*ESE",
                                  "SYST:STEP"])
def test_missing_parameter(text: str) -> None:
    assert error_codes(text) == [-109]


@pytest.mark.parametrize("text", ["FREQ 1,2", "*RST 1", "*CLS ON", "MEAS:SPE? STAT",
                                  "MEAS:CURR? STAT,ROT", "FREQ? MAX,MIN", "*IDN? 1",
                                  "MODE DUAL,STAT", "SYST:ERR? 1"])
def test_parameter_not_allowed(text: str) -> None:
    assert error_codes(text) == [-108]


def test_query_argument_of_the_wrong_kind() -> None:
    # FREQ? takes MIN|MAX|DEF; a number there is the wrong data type.
    assert error_codes("FREQ? 47500") == [-104]


@pytest.mark.parametrize("text", ["FREQ 1,", "FREQ ,1", "FREQ 1,,2", "FREQ 47.5.3",
                                  "FREQ 1e", "FREQ +", "FREQ 4 7", "FREQ 'abc", "FREQ #X1",
                                  "FREQ #", "FREQ 1 e5", "FREQ 'a'b"])
def test_malformed_parameter_is_a_syntax_error(text: str) -> None:
    codes = error_codes(text)
    assert codes in ([-102], [-104]), codes


def test_bad_exponent_suffix_is_a_type_error_not_a_crash() -> None:
    assert error_codes("FREQ 1e") == [-104]  # "E" read as a suffix, not accepted
    assert error_codes("FREQ 1 e5") == [-102]


# --- numbers and units --------------------------------------------------------------------


@pytest.mark.parametrize(
    ("text", "value"),
    [("FREQ 47500", 47500.0), ("FREQ 4.75e4", 47500.0), ("FREQ 4.75E+4", 47500.0),
     ("FREQ +47500.", 47500.0), ("FREQ 475e2HZ", 47500.0), ("FREQ 47.5kHz", 47500.0),
     ("FREQ 47.5 KHZ", 47500.0), ("FREQ 47.51khz", 47510.0), ("FREQ 0.0475 MHZ", 47500.0),
     ("FREQ 0.0475MAHZ", 47500.0), ("FREQ 47500 Hz", 47500.0), ("FREQ 47505.93824228029",
     47505.93824228029), ("FREQ 0.0000000000000000000000000475e30", 47500.0)],
)
def test_frequency_numbers_and_suffixes(text: str, value: float) -> None:
    assert one(text).args == (value,)


@pytest.mark.parametrize(
    ("text", "cid", "value"),
    [("PHAS 30 DEG", CommandId.PHAS, 30.0), ("PHAS -90deg", CommandId.PHAS, -90.0),
     ("PHAS -180", CommandId.PHAS, -180.0), ("PHAS .5", CommandId.PHAS, 0.5),
     ("VOLT 300 V", CommandId.VOLT, 300.0), ("VOLT 0.3KV", CommandId.VOLT, 300.0),
     ("VOLT 150000 MV", CommandId.VOLT, 150.0), ("VOLT 0", CommandId.VOLT, 0.0),
     ("LOAD:TORQ 0.2 NM", CommandId.LOAD_TORQ, 0.2), ("LOAD:TORQ 200MNM",
     CommandId.LOAD_TORQ, 0.2), ("OUTP:RAMP 100 MS", CommandId.OUTP_RAMP, 0.1),
     ("OUTP:RAMP 2 S", CommandId.OUTP_RAMP, 2.0), ("OUTP:RAMP 0", CommandId.OUTP_RAMP, 0.0),
     ("SYST:STEP 500 US", CommandId.SYST_STEP, 0.0005), ("SYST:STEP 60", CommandId.SYST_STEP,
     60.0), ("SYST:STEP 1e-9", CommandId.SYST_STEP, 1e-9)],
)
def test_units_of_every_quantity(text: str, cid: CommandId, value: float) -> None:
    assert one(text) == Command(cid, False, (value,))


def test_radians_convert_to_degrees() -> None:
    (value,) = one("PHAS 1 RAD").args
    assert math.isclose(value, 180.0 / math.pi, rel_tol=1e-15)


@pytest.mark.parametrize("text", ["FREQ 30 DEG", "PHAS 1 HZ", "VOLT 3 S", "FREQ 1 FOO",
                                  "LOAD:TORQ 1 N", "OUTP:RAMP 1 MIN", "*ESE 1 V"])
def test_suffix_of_another_quantity_is_a_type_error(text: str) -> None:
    assert error_codes(text) == [-104]


@pytest.mark.parametrize(
    "text",
    ["FREQ 39999.99", "FREQ 60000.01", "FREQ 70 KHZ", "FREQ 47.5 MHZ", "FREQ -47500",
     "PHAS 180.0001", "PHAS -181", "VOLT -1", "VOLT 350.5", "LOAD:TORQ 2.1", "LOAD:TORQ -0.1",
     "OUTP:RAMP 10.5", "OUTP:RAMP -1", "SYST:STEP 0", "SYST:STEP -1", "SYST:STEP 60.1",
     "*ESE 256", "*ESE -1", "*SRE 300", "FREQ 1e99999999999999999999",
     "FREQ -1e99999999999999999999", "FREQ 1e-99999999999999999999", "FREQ 1e400",
     "FREQ 9e999999 KHZ", "VOLT -9e999999 KV"],
)
def test_out_of_range(text: str) -> None:
    assert error_codes(text) == [-222]


def test_range_ends_are_inclusive() -> None:
    assert one("FREQ 40000").args == (40000.0,)
    assert one("FREQ 60000").args == (60000.0,)
    assert one("PHAS 180").args == (180.0,)
    assert one("VOLT 350").args == (350.0,)
    assert one("LOAD:TORQ 2").args == (2.0,)
    assert one("OUTP:RAMP 10").args == (10.0,)


@pytest.mark.parametrize(
    ("text", "value"),
    [("FREQ MIN", 40000.0), ("FREQ MAX", 60000.0), ("FREQ DEF", 47500.0),
     ("FREQ minimum", 40000.0), ("FREQ MAXIMUM", 60000.0), ("FREQ default", 47500.0),
     ("PHAS MIN", -180.0), ("VOLT DEF", 300.0), ("OUTP:RAMP DEF", 0.1),
     ("LOAD:TORQ MAX", 2.0), ("SYST:STEP MAX", 60.0)],
)
def test_min_max_def_keywords(text: str, value: float) -> None:
    assert one(text).args == (value,)


@pytest.mark.parametrize("text", ["SYST:STEP MIN", "SYST:STEP DEF", "FREQ MINI", "FREQ ON",
                                  "FREQ INF"])
def test_undefined_numeric_keyword(text: str) -> None:
    assert error_codes(text) == [-224]


def test_integer_parameters_round_and_take_non_decimal_forms() -> None:
    assert one("*ESE 32").args == (32,)
    assert one("*ESE 31.5").args == (32,)
    assert one("*ESE 3.2e1").args == (32,)
    assert one("*ESE #H20").args == (32,)
    assert one("*ESE #h2f").args == (47,)
    assert one("*ESE #Q40").args == (32,)
    assert one("*ESE #B100000").args == (32,)
    assert one("*SRE 255").args == (255,)
    assert isinstance(one("*ESE 32").args[0], int)


@pytest.mark.parametrize("text", ["FREQ 'abc'", 'FREQ "47500"', "FREQ #15abcde", "MODE 1",
                                  "MODE 'DUAL'", "OUTP 'ON'", "OUTP 1 V", "DIR 0",
                                  "MEAS:CURR? 1"])
def test_wrong_data_type(text: str) -> None:
    assert error_codes(text) == [-104]


def test_string_quotes_are_unescaped() -> None:
    from usmdrive.protocol.lexer import StringToken, lex_line

    (unit,) = lex_line("X 'it''s', \"say \"\"hi\"\"\"")
    assert unit.params == (StringToken("it's"), StringToken('say "hi"'))


# --- booleans and enumerations ----------------------------------------------------------


@pytest.mark.parametrize(
    ("text", "value"),
    [("OUTP ON", True), ("OUTP OFF", False), ("OUTP 1", True), ("OUTP 0", False),
     ("outp on", True), ("OUTP:STAT OFF", False), ("OUTP 0.4", False), ("OUTP 2", True),
     ("OUTP -1", True), ("SYST:POW ON", True), ("SYST:POW 0", False)],
)
def test_booleans(text: str, value: bool) -> None:
    assert one(text).args == (value,)


@pytest.mark.parametrize("text", ["OUTP YES", "OUTP TRUE", "SYST:POW OFFF"])
def test_bad_boolean_keyword(text: str) -> None:
    assert error_codes(text) == [-224]


@pytest.mark.parametrize(
    ("text", "mode"),
    [("MODE STAT", Mode.STAT), ("MODE STATOR", Mode.STAT), ("MODE rot", Mode.ROT),
     ("MODE ROTor", Mode.ROT), ("MODE DUAL", Mode.DUAL), ("MODE DIFF", Mode.DIFF),
     ("MODE differential", Mode.DIFF)],
)
def test_mode_short_and_long(text: str, mode: Mode) -> None:
    assert one(text) == Command(CommandId.MODE, False, (mode,))


@pytest.mark.parametrize("text", ["MODE STA", "MODE DIFFER", "MODE BOTH", "DIR FORWARD",
                                  "DIR LEFT"])
def test_unknown_enumeration_value(text: str) -> None:
    assert error_codes(text) == [-224]


def test_keyword_longer_than_twelve_characters_is_too_much_data() -> None:
    assert error_codes("MODE DIFFERENTIALXX") == [-223]
    assert error_codes("OUTP ONONONONONONON") == [-223]
    assert error_codes("FREQ MAXIMUMMAXIMUM") == [-223]


def test_direction() -> None:
    assert one("DIR FWD").args == (Direction.FWD,)
    assert one("direction rev").args == (Direction.REV,)


@pytest.mark.parametrize(
    ("text", "args"),
    [("MEAS:CURR?", ()), ("MEAS:CURR? STAT", (Vibrator.STAT,)),
     ("MEAS:CURR? ROT", (Vibrator.ROT,)), ("MEAS:CURR? stator", (Vibrator.STAT,)),
     ("MEASURE:CURRENT? ROTOR", (Vibrator.ROT,)), ("MEAS:PHAS? ROT", (Vibrator.ROT,)),
     ("MEAS:TEMP? STAT", (Vibrator.STAT,)), ("MEAS:TEMP?", ())],
)
def test_optional_vibrator_argument(text: str, args: tuple[object, ...]) -> None:
    assert one(text).args == args


def test_relative_path_pitfall_is_an_undefined_header() -> None:
    # Strict SCPI: after SYST:STEP the path is SYST, so SYST:TIME? means SYST:SYST:TIME?.
    assert ids("SYST:STEP 0.5;SYST:TIME?") == [CommandId.SYST_STEP, -113]
    assert ids("SYST:STEP 0.5;TIME?") == [CommandId.SYST_STEP, CommandId.SYST_TIME]
    assert ids("SYST:STEP 0.5;:SYST:TIME?") == [CommandId.SYST_STEP, CommandId.SYST_TIME]


def test_parameter_type_descriptions() -> None:
    from usmdrive.protocol.commands import SPECS

    assert SPECS[CommandId.OUTP].param.describe() == "ON|OFF|1|0"  # type: ignore[union-attr]
    assert SPECS[CommandId.MODE].param.describe() == (  # type: ignore[union-attr]
        "STATor|ROTor|DUAL|DIFFerential")
    assert SPECS[CommandId.SYST_STEP].param.describe() == "(0..60] s"  # type: ignore[union-attr]
    assert SPECS[CommandId.FREQ].param.describe() == "[40000..60000] Hz"  # type: ignore[union-attr]


def test_optional_vibrator_argument_rejects_other_words() -> None:
    assert error_codes("MEAS:CURR? DUAL") == [-224]


@pytest.mark.parametrize(("text", "limit"), [("FREQ? MIN", Limit.MIN), ("VOLT? max", Limit.MAX),
                                             ("PHAS? DEF", Limit.DEF)])
def test_numeric_query_takes_a_limit_keyword(text: str, limit: Limit) -> None:
    assert one(text).args == (limit,)


def test_errors_keep_their_place_in_the_line() -> None:
    assert ids("FREQ 1;FREQ?;FOO;MODE DUAL") == [-222, CommandId.FREQ, -113, CommandId.MODE]


def test_parse_errors_carry_a_detail_but_standard_text() -> None:
    (err,) = parse_line("FREQ 70000")
    assert isinstance(err, ScpiError)
    assert err.text == "Data out of range"
    assert "70000" in err.detail
    assert "70000" in str(err)


def test_a_line_parsed_again_gives_the_same_commands() -> None:
    first = parse_line("SOUR:FREQ 47000;PHAS 10;:MEAS:SPE?")
    again = parse_line("SOUR:FREQ 47000;PHAS 10;:MEAS:SPE?")
    assert again == first
    assert [c.id for c in again] == [CommandId.FREQ, CommandId.PHAS, CommandId.MEAS_SPE]


def test_a_line_with_an_error_gives_a_fresh_error_each_time() -> None:
    first = parse_line("FREQ 1;NOPE?")
    again = parse_line("FREQ 1;NOPE?")
    assert isinstance(first[0], ScpiError) and isinstance(again[0], ScpiError)
    assert first[0] is not again[0]
    assert [type(item) for item in again] == [ScpiError, ScpiError]


def test_the_parsed_lines_kept_stay_bounded() -> None:
    from usmdrive.protocol import parser

    for n in range(3 * parser.PARSED_LINES_KEPT):
        assert parse_line(f"FREQ {40000 + n}")[0] == Command(CommandId.FREQ, False, (40000.0 + n,))
    assert len(parser._PARSED) <= parser.PARSED_LINES_KEPT
    assert parse_line("FREQ 40000") == (Command(CommandId.FREQ, False, (40000.0,)),)
