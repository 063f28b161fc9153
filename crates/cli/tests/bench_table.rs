//! The bench table's FMA peak, derived from `/proc/cpuinfo` text.

use nidapbc::bench_table::peak_from_cpuinfo;

#[test]
fn peak_is_derived_from_cpuinfo_text() {
    let text = "processor\t: 0\nvendor_id\t: AuthenticAMD\ncpu family\t: 25\nmodel name\t: AMD EPYC\ncpu MHz\t\t: 2596.150\nflags\t\t: fpu sse2 avx fma avx2 avx512f\n\nprocessor\t: 1\nvendor_id\t: AuthenticAMD\n";
    let peak = peak_from_cpuinfo(text).expect("a clock is given");
    assert_eq!(peak.cores, 2);
    assert_eq!(peak.flops_per_cycle, 16.0);
    assert!((peak.per_core_gflops() - 41.54).abs() < 0.01);
    assert!(peak_from_cpuinfo("no clock here").is_none());
}
