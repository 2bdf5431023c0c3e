//! `cargo bench -p fastumi-baton-mini`: the same figures as `fastumi bench mini`, built
//! optimized (a plain binary, no criterion), printed as JSON.

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let config = fastumi_baton_mini::bench::BenchConfig::default();
    let rt = tokio::runtime::Runtime::new()?;
    let report = rt.block_on(fastumi_baton_mini::bench::run(&config))?;
    println!("{}", serde_json::to_string_pretty(&report)?);
    Ok(())
}
