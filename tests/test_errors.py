from mtlfalsify.errors import SpecError, TraceError, UnknownNameError


def test_spec_error_renders_location_line_and_caret():
    err = SpecError(
        "unexpected ')'",
        path="a.mtl",
        line=2,
        column=5,
        source_line="G (x))",
        expected="a formula",
    )
    assert str(err) == (
        "a.mtl:2:5: error: unexpected ')'; expected a formula\n    G (x))\n        ^"
    )


def test_caret_stays_under_the_column_after_tabs():
    err = SpecError("bad", path="a.mtl", line=1, column=4, source_line="\tG\tx")
    shown, caret = str(err).splitlines()[1:]
    assert shown[4:] == "\tG\tx".expandtabs()
    assert shown[4 + caret.index("^") - 4] == "x"


def test_trace_error_names_file_line_and_column():
    err = TraceError("not a number: 'abc'", path="t.csv", row=3, column="x")
    assert str(err) == "t.csv: line 3: column 'x': error: not a number: 'abc'"


def test_unknown_name_suggests_the_closest():
    err = UnknownNameError("falsifier", "cross-entropi", ["uniform", "cross-entropy"])
    assert "did you mean 'cross-entropy'?" in str(err)
    assert isinstance(err, KeyError)
