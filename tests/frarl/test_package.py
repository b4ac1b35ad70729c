import frarl


def test_library_api_is_reachable_from_the_package():
    from frarl.evaluation import evaluate
    from frarl.training import train

    assert frarl.train is train
    assert frarl.evaluate is evaluate
    assert sorted(frarl.__all__) == frarl.__all__
