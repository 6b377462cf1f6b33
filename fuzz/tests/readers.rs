//! Every reader of user files on 10,000 mutated inputs (`SLR_FUZZ_ITERS` changes the count):
//! no panic, no input slower than a second, no allocation above 1 GiB (the guard allocator
//! stops the process naming the reader and the input).

#[global_allocator]
static GUARD: fuzz::GuardAlloc = fuzz::GuardAlloc;

#[test]
fn no_reader_panics_hangs_or_allocates_without_bound() {
    fuzz::watchdog();
    fuzz::quiet_panics();
    let iters = fuzz::iterations(10_000);
    let mut failed = Vec::new();
    for reader in fuzz::readers() {
        if reader.seeds.is_empty() {
            assert!(
                testkit::skips_allowed(),
                "{}: no seeds (they come from the shared folder); set SLR_ALLOW_SKIP=1 to skip",
                reader.name
            );
            eprintln!("skipping (SLR_ALLOW_SKIP) {}: no seeds", reader.name);
            continue;
        }
        let report = fuzz::run(&reader, iters, 0x5EED);
        println!("{}", report.line());
        for (k, msg, path) in &report.panics {
            failed.push(format!(
                "{} input {k} panicked: {msg} ({})",
                reader.name,
                path.display()
            ));
        }
        for (k, secs, path) in &report.slow {
            failed.push(format!(
                "{} input {k} took {secs:.2} s ({})",
                reader.name,
                path.display()
            ));
        }
        // Both outcomes occur: the seeds pass, and mutations are refused.
        assert!(
            report.accepted > 0 && report.refused > 0,
            "{}",
            report.line()
        );
    }
    assert!(failed.is_empty(), "{}", failed.join("\n"));
}
