//! Sun and sky on the ground: the density of a sun shadow that a sun of a given height and a
//! uniform sky give, and the reverse — the sun's irradiance and the sky's colour that reproduce a
//! shadow density and tint measured in the photo.
//!
//! # The model
//! The ground (a horizontal diffuse surface) receives `sun · sin e` from a sun of irradiance
//! `sun` at elevation `e` and `sky` from a uniform sky of radiance `sky` (irradiance π·sky on a
//! horizontal surface, and a diffuse surface's radiance is albedo/π of its irradiance, so the sky
//! adds `albedo · sky` to its brightness: Cycles' world colour and the renderer's ambient).
//! A full sun shadow keeps only the sky's share, so its opacity is
//! `density = sun·sin e / (sun·sin e + sky)`: a low sun casts lighter shadows than a high one
//! (at the default sun 0.9 and sky 0.35: 0.65 at 45°, 0.40 at 15°).

/// Rec. 709 luminance weights (linear RGB).
pub const LUMA: [f32; 3] = [0.2126, 0.7152, 0.0722];

/// Luminance of a linear RGB colour.
pub fn luminance(c: [f32; 3]) -> f32 {
    LUMA[0] * c[0] + LUMA[1] * c[1] + LUMA[2] * c[2]
}

/// Opacity of a full sun shadow on the ground under a sun of irradiance `sun` at `elevation`
/// (radians) and a sky of luminance `sky` (see the module doc).
pub fn shadow_density(sun: f32, elevation: f64, sky: f32) -> f32 {
    let direct = sun * elevation.sin().max(0.0) as f32;
    if direct + sky <= 0.0 {
        return 0.0;
    }
    (direct / (direct + sky)).clamp(0.0, 1.0)
}

/// The sun irradiance that, with a sky of luminance `sky`, gives a shadow of `density` at
/// `elevation` (the inverse of [`shadow_density`]); `None` when no sun does (density 1, or a sun
/// at the horizon).
pub fn sun_for_density(density: f32, elevation: f64, sky: f32) -> Option<f32> {
    let s = elevation.sin() as f32;
    if !(0.0..1.0).contains(&density) || s <= 1e-3 || sky <= 0.0 {
        return None;
    }
    Some(density * sky / ((1.0 - density) * s))
}

/// The sky colour that makes a shadow of `density` and `tint` (shadowed/lit ratio per channel
/// over its luminance, [`super::SunEstimate::tint`]) under a white sun of irradiance `sun` at
/// `elevation`: in channel c the shadow keeps `r_c = sky_c / (sun·sin e + sky_c)`, so
/// `sky_c = r_c · sun·sin e / (1 − r_c)`. Channels are clamped to a ratio below 1.
pub fn sky_for_tint(density: f32, tint: [f32; 3], sun: f32, elevation: f64) -> [f32; 3] {
    let direct = sun * elevation.sin().max(0.0) as f32;
    let keep = 1.0 - density;
    tint.map(|t| {
        let r = (keep * t).clamp(0.0, MAX_CHANNEL_RATIO);
        r * direct / (1.0 - r)
    })
}

/// Largest shadowed/lit ratio a channel may have (a channel the shadow leaves untouched would
/// need an infinite sky).
const MAX_CHANNEL_RATIO: f32 = 0.95;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn low_suns_cast_lighter_shadows() {
        let high = shadow_density(0.9, 45f64.to_radians(), 0.35);
        let low = shadow_density(0.9, 15f64.to_radians(), 0.35);
        assert!((high - 0.645).abs() < 0.01, "{high}");
        assert!((low - 0.40).abs() < 0.01, "{low}");
        assert_eq!(shadow_density(0.0, 0.5, 0.0), 0.0);
    }

    #[test]
    fn the_inverse_reproduces_the_density_and_tint() {
        let e = 35f64.to_radians();
        let sun = sun_for_density(0.55, e, 0.3).unwrap();
        assert!((shadow_density(sun, e, 0.3) - 0.55).abs() < 1e-5);
        assert!(sun_for_density(1.0, e, 0.3).is_none());
        let tint = [0.9, 1.0, 1.25];
        let sky = sky_for_tint(0.55, tint, sun, e);
        let direct = sun * e.sin() as f32;
        for k in 0..3 {
            let r = sky[k] / (direct + sky[k]);
            assert!((r - 0.45 * tint[k]).abs() < 1e-4, "{k}: {r}");
        }
        assert!(sky[2] > sky[1] && sky[1] > sky[0]);
    }
}
