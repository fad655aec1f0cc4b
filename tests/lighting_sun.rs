//! The sun from the photo's cast shadows (issue 16): synthetic street photos with a known sun
//! and people-like casters on a textured ground (`lighting::synth`) give the sun's azimuth and
//! elevation within 10°; the same scenes under an overcast sky give "no sun".

use svm_insert::lighting::synth::{scene, Light};
use svm_insert::lighting::{estimate_sun, SunFinding};

/// The tolerance on the azimuth and the elevation (degrees).
const TOLERANCE_DEG: f64 = 10.0;

fn angle_diff_deg(a: f64, b: f64) -> f64 {
    ((a - b).to_degrees() + 540.0).rem_euclid(360.0) - 180.0
}

#[test]
fn a_known_sun_is_found_within_ten_degrees() {
    let suns = [
        (90.0, 35.0),
        (-60.0, 45.0),
        (150.0, 30.0),
        (30.0, 25.0),
        (-130.0, 55.0),
        (120.0, 20.0),
    ];
    for (k, &(az, el)) in suns.iter().enumerate() {
        let s = scene(640, 480, 4, &Light::sunny(az, el), 100 + k as u64).unwrap();
        let found = estimate_sun(&s.photo, &s.camera, &s.casters, &[]).unwrap();
        let SunFinding::Found(e) = found else {
            panic!("sun {az}°/{el}°: {found:?}");
        };
        let da = angle_diff_deg(e.azimuth, az.to_radians());
        let de = e.elevation.to_degrees() - el;
        eprintln!(
            "sun {az:>6}°/{el:>4}°: found {:>7.1}°/{:>5.1}° (Δ {da:+.1}°, {de:+.1}°), density {:.2}, hardness {:.2}, tint {:?}, {} casters",
            e.azimuth.to_degrees(),
            e.elevation.to_degrees(),
            e.density,
            e.hardness,
            e.tint,
            e.casters
        );
        assert!(
            da.abs() <= TOLERANCE_DEG,
            "sun {az}°/{el}°: azimuth off by {da:.1}°"
        );
        assert!(
            de.abs() <= TOLERANCE_DEG,
            "sun {az}°/{el}°: elevation off by {de:.1}°"
        );
        // Sky-lit shadows: darker than the lit ground, bluer than it.
        assert!(e.density > 0.3 && e.density < 0.95, "{}", e.density);
        assert!(e.tint[2] > e.tint[0], "{:?}", e.tint);
    }
}

#[test]
fn no_cast_shadows_means_no_sun() {
    for seed in 0..4 {
        let s = scene(640, 480, 4, &Light::overcast(), 200 + seed).unwrap();
        let found = estimate_sun(&s.photo, &s.camera, &s.casters, &[]).unwrap();
        assert!(
            matches!(found, SunFinding::NoSun(_)),
            "overcast scene {seed}: {found:?}"
        );
    }
    // Nobody to cast a shadow.
    let s = scene(640, 480, 0, &Light::sunny(90.0, 35.0), 1).unwrap();
    assert!(matches!(
        estimate_sun(&s.photo, &s.camera, &s.casters, &[]).unwrap(),
        SunFinding::NoSun(_)
    ));
}

#[test]
fn a_reading_of_the_photo_made_before_the_camera_gives_the_same_light() {
    // The main command reads the pixels the light needs while the detector loads
    // (`lighting::SunPhoto`, `environment::PhotoCells`) and looks the camera's rays up in them
    // afterwards: the same sun and the same light probe as reading the photo then.
    use svm_insert::lighting::environment::{PhotoCells, PhotoEnvironment};
    use svm_insert::lighting::{estimate_sun_in, SunPhoto};
    for (k, light) in [Light::sunny(60.0, 35.0), Light::overcast()]
        .iter()
        .enumerate()
    {
        let s = scene(640, 480, 4, light, 300 + k as u64).unwrap();
        let direct = estimate_sun(&s.photo, &s.camera, &s.casters, &[]).unwrap();
        let read = SunPhoto::new(&s.photo);
        let from_read = estimate_sun_in(&read, &s.camera, &s.casters, &[]).unwrap();
        assert_eq!(format!("{direct:?}"), format!("{from_read:?}"));
        assert_eq!(
            PhotoEnvironment::measure(&s.photo, &s.camera).unwrap(),
            PhotoEnvironment::measure_cells(&PhotoCells::new(&s.photo), &s.camera).unwrap()
        );
    }
    // A reading of another photo's size is refused, as the photo itself would be.
    let s = scene(640, 480, 4, &Light::sunny(60.0, 35.0), 300).unwrap();
    let other = scene(320, 240, 2, &Light::sunny(60.0, 35.0), 300).unwrap();
    assert!(estimate_sun_in(&SunPhoto::new(&other.photo), &s.camera, &s.casters, &[]).is_err());
    assert!(PhotoEnvironment::measure_cells(&PhotoCells::new(&other.photo), &s.camera).is_err());
}
