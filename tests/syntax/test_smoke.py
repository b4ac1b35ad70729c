from mtlfalsify.syntax import ast, parse_formula, parse_specs


def test_frarl_spec_file_parses():
    specs = parse_specs(
        """
        const a_max = 10
        const delta = 0.3
        let s_safe = (v_ego^2 - v_lead^2) / (2*a_max) + v_ego*delta
        let collision = gap <= 0
        spec safe = G (!collision & v_ego >= 0)
        spec keeps_distance = G[0, 20] (gap >= s_safe)
        """
    )
    assert list(specs) == ["safe", "keeps_distance"]
    assert specs["safe"] == ast.Always(
        ast.And(
            ast.Not(ast.Predicate("<=", ast.Signal("gap"), ast.Num(0.0))),
            ast.Predicate(">=", ast.Signal("v_ego"), ast.Num(0.0)),
        )
    )
    assert specs["keeps_distance"].interval == ast.Interval(0.0, 20.0)


def test_bare_formula():
    assert parse_formula("F[1, 2] x < 3") == ast.Eventually(
        ast.Predicate("<", ast.Signal("x"), ast.Num(3.0)), ast.Interval(1.0, 2.0)
    )
