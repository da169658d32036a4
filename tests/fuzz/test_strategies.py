"""The strategies of usmdrive.testing.strategies agree with the parser, unit by unit."""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from tests.fuzz.profiles import budget
from usmdrive.protocol import COMMAND_TABLE, ScpiError, parse_line
from usmdrive.protocol.commands import CommandSpec
from usmdrive.testing import strategies as usm


@budget(300)
@given(unit=usm.valid_commands())
def test_a_valid_unit_parses_into_its_command(unit: usm.ScpiText) -> None:
    assert parse_line(unit.text) == (unit.command,)


@budget(300)
@given(unit=usm.invalid_commands())
def test_an_invalid_unit_pushes_its_one_error(unit: usm.ScpiText) -> None:
    items = parse_line(unit.text)
    assert len(items) == 1
    assert isinstance(items[0], ScpiError), items
    assert items[0].code == unit.error, (unit.text, items[0])


@budget(200)
@given(units=st.lists(st.one_of(usm.valid_commands(), usm.invalid_commands()),
                      min_size=1, max_size=6))
def test_units_joined_on_one_line_keep_their_meaning(units: list[usm.ScpiText]) -> None:
    items = parse_line(usm.join_units([u.text for u in units]))
    expected = [u.command if u.valid else u.error for u in units]
    got = [i.code if isinstance(i, ScpiError) else i for i in items]
    assert got == expected


@budget(100)
@given(data=st.binary(max_size=60), pieces=st.data())
def test_chunked_pieces_join_back(data: bytes, pieces: st.DataObject) -> None:
    assert b"".join(pieces.draw(usm.chunked(data))) == data


@pytest.mark.parametrize("spec", COMMAND_TABLE, ids=lambda s: s.id.value)
@budget(8)
@given(data=st.data())
def test_every_command_of_the_table_is_drawn_and_parses(spec: CommandSpec,
                                                        data: st.DataObject) -> None:
    unit = data.draw(usm.valid_commands([spec]))
    assert unit.command is not None and unit.command.id is spec.id
    assert parse_line(unit.text) == (unit.command,)
    bad = data.draw(usm.invalid_commands([spec]))
    items = parse_line(bad.text)
    assert [i.code for i in items if isinstance(i, ScpiError)] == [bad.error], bad


def test_excluding_every_form_is_refused() -> None:
    with pytest.raises(ValueError, match="no command form"):
        usm.valid_commands(exclude={spec.id for spec in COMMAND_TABLE})
