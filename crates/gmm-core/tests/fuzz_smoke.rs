//! A short run of the fuzz harness (`examples/fuzz.rs`): the long recorded run uses the same code
//! (`make fuzz`).

#[path = "../examples/fuzz.rs"]
#[allow(dead_code)]
mod fuzz;

#[test]
fn a_few_thousand_fuzz_inputs_neither_panic_nor_answer_nan() {
    let c = fuzz::run(4000, 7);
    assert_eq!(c.inputs, 4000);
    assert_eq!(c.panics, 0, "{:#?}", c.examples);
    assert_eq!(c.nan_answers, 0, "{:#?}", c.examples);
    // Both sides are exercised: inputs that plan, and each family of refusal.
    assert!(c.accepted > 1000, "{c:?}");
    let kinds: Vec<&str> = c.rejected.keys().map(String::as_str).collect();
    for family in [
        "ModelError::Json",
        "QueryError::OutOfRange",
        "PlannerError::Config",
        "QueryError::DegenerateOrientation",
    ] {
        assert!(
            kinds.iter().any(|k| k.starts_with(family)),
            "no {family} in {kinds:?}"
        );
    }
}
