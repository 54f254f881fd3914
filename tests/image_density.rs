//! Image densities against the same densities written as expressions, on every backend:
//! PNGs generated here with the `image` crate (16-bit gray, so quantization is below
//! 1e-5), bilinear interpolation, the edge clamp, the row order, `invert`, `gamma` and
//! the luminance of RGB; and the errors of a missing or unusable image.

mod common;

use common::{compare_sums, scenario, sums_at, write_gray16};

/// A 2 × 1 box (so x and y scale differently) with four vehicles and `density`.
fn strip(density: &str, resolution: u32) -> covgrid::scenario::Scenario {
    scenario(&format!(
        "[domain]\nboundary = [[0.0, 0.0], [2.0, 0.0], [2.0, 1.0], [0.0, 1.0]]\n[grid]\nresolution = {resolution}\n[density]\n{density}\n[vehicles]\npositions = [[0.3, 0.2], [1.4, 0.7], [0.8, 0.5], [1.7, 0.15]]\n"
    ))
}

/// The image scenario `a` gives the expression scenario `b`'s sums to `tol`.
fn same_sums(a: &covgrid::scenario::Scenario, b: &covgrid::scenario::Scenario, tol: f64) {
    common::assert_same_sums("image_density", a, b, 2.0, tol);
}

#[test]
fn an_image_is_its_bilinear_function_written_as_an_expression() {
    // A bilinear g sampled at the centres of a 40 × 25 image over [0, 2] × [0, 1]: texel
    // (c, r) is centred at x = (c + ½)/20, y = 1 − (r + ½)/25 (row 0 at the top). Bilinear
    // interpolation reproduces g between the outermost texel centres and holds the edge
    // value beyond them, which is g at the clamped point.
    let g = |x: f64, y: f64| 0.2 + 0.3 * x + 0.4 * y * (1.0 - 0.3 * x);
    let path = write_gray16("bilinear.png", 40, 25, |c, r| {
        g(
            (f64::from(c) + 0.5) / 20.0,
            1.0 - (f64::from(r) + 0.5) / 25.0,
        )
    });
    let image = strip(
        &format!("kind = \"image\"\npath = \"{}\"", path.display()),
        128,
    );
    let expression = strip(
        "kind = \"expression\"\nexpr = \"0.2 + 0.3 * clamp(x, 0.025, 1.975) + 0.4 * clamp(y, 0.02, 0.98) * (1 - 0.3 * clamp(x, 0.025, 1.975))\"",
        128,
    );
    // Quantization: 0.5/65535 against values of at least 0.2.
    same_sums(&image, &expression, 5e-5);
    // And it is not the unclamped function (the comparison can tell).
    let unclamped = strip(
        "kind = \"expression\"\nexpr = \"0.2 + 0.3 * x + 0.4 * y * (1 - 0.3 * x)\"",
        128,
    );
    let lattice: Vec<_> = image
        .positions
        .iter()
        .map(|&p| image.problem.grid.snap(p))
        .collect();
    let mut cpu = covgrid::cpu::CpuBackend::new(&image.problem, image.positions.len());
    let mut other = covgrid::cpu::CpuBackend::new(&unclamped.problem, unclamped.positions.len());
    assert!(compare_sums(
        &sums_at(&image, &mut cpu, &lattice),
        &sums_at(&unclamped, &mut other, &lattice),
        2.0,
        5e-5
    )
    .is_err());
}

#[test]
fn invert_and_gamma_apply_to_each_texel() {
    // One texel per cell (centres coincide), so φ is the transformed texel itself.
    let g = |x: f64, y: f64| 0.1 + 0.35 * x + 0.2 * (6.0 * y).sin().abs();
    let path = write_gray16("texels.png", 64, 32, |c, r| {
        g(
            (f64::from(c) + 0.5) / 32.0,
            1.0 - (f64::from(r) + 0.5) / 32.0,
        )
    });
    let image = strip(
        &format!(
            "kind = \"image\"\npath = \"{}\"\ninvert = true\ngamma = 2.5",
            path.display()
        ),
        64,
    );
    let expression = strip(
        "kind = \"expression\"\nexpr = \"(1 - (0.1 + 0.35 * x + 0.2 * abs(sin(6 * y))))^2.5\"",
        64,
    );
    // Quantization 0.5/65535 through (1 − v)^2.5 with 1 − v ≥ 0.2: below 1e-4 relative.
    same_sums(&image, &expression, 1e-4);
}

#[test]
fn colour_images_weigh_their_channels_by_luminance() {
    let path = common::scratch("colour.png");
    image::RgbImage::from_pixel(8, 4, image::Rgb([200, 100, 50]))
        .save(&path)
        .unwrap();
    let image = strip(
        &format!("kind = \"image\"\npath = \"{}\"", path.display()),
        32,
    );
    let luminance = (0.2126 * 200.0 + 0.7152 * 100.0 + 0.0722 * 50.0) / 255.0;
    let expression = strip(
        &format!("kind = \"expression\"\nexpr = \"{luminance:?}\""),
        32,
    );
    same_sums(&image, &expression, 1e-6);
}

#[test]
fn image_errors_name_the_field() {
    let text = |density: &str| {
        format!("[domain]\nboundary = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]\n[density]\n{density}\n[vehicles]\ncount = 2\n")
    };
    let parse = |density: &str| {
        covgrid::scenario::parse(&text(density), std::path::Path::new("/nowhere/s.toml"))
            .unwrap_err()
    };
    let e = parse("kind = \"image\"\npath = \"missing.png\"");
    assert_eq!(e.exit_code(), 2);
    let shown = e.to_string();
    assert!(
        shown.starts_with("/nowhere/s.toml:5:8: density.path: cannot read '/nowhere/missing.png'"),
        "{shown}"
    );
    let garbage = common::scratch("garbage.png");
    std::fs::write(&garbage, b"not an image").unwrap();
    let e = parse(&format!(
        "kind = \"image\"\npath = \"{}\"",
        garbage.display()
    ));
    assert!(e.to_string().contains("density.path: cannot"), "{e}");
    let e = parse("kind = \"image\"\npath = \"x.png\"\ngamma = 0.0");
    assert!(
        e.to_string()
            .contains("density.gamma: must be positive, got 0"),
        "{e}"
    );
}
