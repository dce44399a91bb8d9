//! State estimation from IMU samples and event features: particle filters, Kalman baselines,
//! FastSLAM. `no_std`; randomness from [`crate::rng::SeededRng`].
//!
//! Visual-inertial pose (paper 000): [`imu`] propagation, the [`camera`] model, feature
//! [`track`] inputs and their event front end [`events`] (corners → tracks), the shared landmark [`map`], the [`vio`] front end, the particle filter
//! [`pf`] and its EKF baseline [`ekf`]; [`rotation`] estimates a pure rotation from tracks,
//! [`cmax`] the angular velocity from events by contrast maximisation. Planar SLAM (paper 003):
//! [`fastslam`].

/// The run-time dispatch of a kernel compiled several times: calls the first build whose CPU
/// features are all present (`is_x86_feature_detected!`, x86-64 with `std` only; a build
/// marked `#[cfg(…)]` is tried only under that cfg), else the plain build, with the same
/// arguments:
///
/// `dispatch!((args…); #[cfg(evstream_avx512)] ["avx512f"] => build_avx512, ["avx2", "fma"]
/// => build_fma; else build_plain)`
///
/// It expands to `return` statements followed by the plain call, so it is the whole body (or
/// the tail) of the dispatching function. Each build listed must be a `#[target_feature]`
/// function enabling only (some of) the features listed with it.
macro_rules! dispatch {
    ($args:tt; $($(#[cfg($cfg:meta)])? [$($feat:tt),+] => $build:path),+; else $plain:path) => {{
        #[cfg(all(feature = "std", target_arch = "x86_64"))]
        {
            $(
                $(#[cfg($cfg)])?
                if true $(&& std::is_x86_feature_detected!($feat))+ {
                    // SAFETY: the only requirement of calling a `#[target_feature]` function
                    // is that the CPU supports its features; the build enables only the
                    // features listed with it (the macro's contract), each checked just above
                    // at run time.
                    return unsafe { $build $args };
                }
            )+
        }
        $plain $args
    }};
}

/// The builds of a plain kernel for CPU features, for [`dispatch!`] (x86-64 with `std`):
/// each `name = "features"` is a `#[target_feature(enable = "features")]` function with the
/// plain function's signature that calls it. The plain function is `#[inline(always)]`, so
/// its code is compiled for those features there.
///
/// `feature_builds!(kernel_plain(a: &mut [f64], n: usize); #[cfg(evstream_avx512)]
/// kernel_avx512 = "avx512f", kernel_avx2 = "avx2");`
macro_rules! feature_builds {
    ($plain:ident $params:tt $(-> $ret:ty)?; $(,)?) => {};
    (
        $plain:ident($($arg:ident: $ty:ty),* $(,)?) $(-> $ret:ty)?;
        $(#[cfg($cfg:meta)])? $name:ident = $feat:literal $(, $($rest:tt)*)?
    ) => {
        #[doc = concat!("[`", stringify!($plain), "`] compiled for `", $feat, "`.")]
        #[cfg(all(feature = "std", target_arch = "x86_64"))]
        $(#[cfg($cfg)])?
        // AVX-512 builds exist on Rust ≥ 1.89 only (`evstream_avx512`, build.rs).
        #[allow(clippy::incompatible_msrv)]
        #[target_feature(enable = $feat)]
        fn $name($($arg: $ty),*) $(-> $ret)? {
            $plain($($arg),*)
        }
        feature_builds!($plain($($arg: $ty),*) $(-> $ret)?; $($($rest)*)?);
    };
}

pub mod camera;
pub mod cmax;
pub mod ekf;
pub mod events;
pub mod fastslam;
pub mod imu;
pub mod map;
pub mod pf;
pub mod rotation;
pub mod track;
pub mod vio;
