//! The training loss's tensor materials and the simulator's f64 materials are one model:
//! same energy for the same F (STYLE.md habit 12).

use burn::prelude::*;
use burn::tensor::TensorData;
use physskin_sim::{LinearElastic, NeoHookean};
use physskin_tests::test_device;
use physskin_train::{DeformationGradients, linear_elastic_energy, neohookean_energy};

#[test]
fn tensor_and_f64_materials_agree() {
    let device = test_device();
    // 64 deformation gradients: stretches, shears, a rotation-like one and an inverted one.
    let fs: Vec<[[f64; 3]; 3]> = (0..64)
        .map(|i| {
            let t = i as f64 * 0.37;
            let mut f = [[0.0; 3]; 3];
            for r in 0..3 {
                for s in 0..3 {
                    f[r][s] = f64::from(r == s) + 0.3 * (t * (1.0 + r as f64) + s as f64).sin();
                }
            }
            if i == 63 {
                f[2][2] = -0.5; // inverted
            }
            f
        })
        .collect();
    let data: Vec<f32> = (0..3)
        .flat_map(|r| fs.iter().flat_map(move |f| (0..3).map(move |s| f[r][s] as f32)))
        .collect();
    // Layout [B = 1, 3, N = 64, 3].
    let t = Tensor::<4>::from_data(TensorData::new(data, [1, 3, 64, 3]), &device);
    let g = DeformationGradients::from_brns(t);
    let (mu, lambda) = (3.4e4, 1.2e5);
    let nh: Vec<f32> =
        neohookean_energy(&g, mu, lambda).into_data().convert::<f32>().try_into_vec().unwrap();
    let le: Vec<f32> =
        linear_elastic_energy(&g, mu, lambda).into_data().convert::<f32>().try_into_vec().unwrap();
    let (snh, sle) = (NeoHookean { mu, lambda }, LinearElastic { mu, lambda });
    for (i, f) in fs.iter().enumerate() {
        let (a, b) = (snh.energy(f), sle.energy(f));
        assert!(
            (nh[i] as f64 - a).abs() <= 1e-4 * a.abs().max(mu),
            "NH {i}: tensor {} vs f64 {a}",
            nh[i]
        );
        assert!(
            (le[i] as f64 - b).abs() <= 1e-4 * b.abs().max(mu),
            "LE {i}: tensor {} vs f64 {b}",
            le[i]
        );
    }
}
