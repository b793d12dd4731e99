generated_by: 'synmandex hands fit-primitives xhand_right.urdf (links refitted: right_hand_index_rota_link2, right_hand_mid_link2,
  right_hand_ring_link2, right_hand_pinky_link2)'
source: xhand_right.urdf
units: metres, link frames
links:
  right_hand_link:
    fit_config: {min_capsules: 1, max_capsules: 16, surface_samples: 3000, iterations: 300, learning_rate: 0.001,
      coverage_margin_mm: 0.8, protrusion_margin_mm: 1.6, protrusion_weight: 1.5, grid_spacing_mm: 1.5, target_coverage: 0.96,
      target_protrusion_p95_mm: 2.8, seed: 0}
    stats: {coverage_frac_within_2mm: 0.965, protrusion_p95_mm: 2.853, protrusion_max_mm: 16.072, num_primitives: 16.0}
    capsules:
    - a: [-0.023436, 0.003339, -0.040957]
      b: [-0.029375, 0.001763, -0.077659]
      radius: 0.02323
    - a: [0.023336, 0.002481, -0.075087]
      b: [-0.008098, -0.000149, -0.052553]
      radius: 0.024263
    - a: [0.002267, -0.003026, -0.085518]
      b: [-0.030064, 0.003278, -0.09062]
      radius: 0.019715
    - a: [-0.004325, -0.000994, -0.021258]
      b: [0.020441, 0.002354, -0.048083]
      radius: 0.024946
    - a: [0.021409, 0.010223, -0.002903]
      b: [0.018787, -0.01406, -0.004244]
      radius: 0.00351
    - a: [-0.017525, 0.00671, -0.107077]
      b: [0.023884, -0.012626, -0.093515]
      radius: 0.007819
    - a: [-0.01578, 0.004029, -0.099189]
      b: [0.007501, -0.003765, -0.092678]
      radius: 0.001853
    - a: [0.005282, 0.006916, -0.109226]
      b: [-0.006625, 0.016346, -0.074902]
      radius: 0.008533
    - a: [-0.007523, -0.021454, -0.002219]
      b: [0.009708, -0.020535, -0.004799]
      radius: 0.003954
    - a: [-0.021594, 0.008594, -0.025924]
      b: [0.015924, -0.013556, -0.027124]
      radius: 0.001162
    - a: [0.028808, 0.007927, -0.024551]
      b: [0.005702, 0.020784, -0.003187]
      radius: 0.005237
    - a: [-0.015849, 0.010467, -0.00822]
      b: [-0.005552, 0.009833, -0.010146]
      radius: 0.002384
    - a: [-0.019761, 0.011157, -0.00286]
      b: [-0.00376, 0.0224, -0.002708]
      radius: 0.004023
    - a: [0.039951, 0.015143, -0.09507]
      b: [0.035859, -0.011831, -0.099339]
      radius: 0.002652
    - a: [-0.025288, 0.017929, -0.023591]
      b: [-0.015847, -0.013873, -0.003004]
      radius: 0.004586
    - a: [-0.022993, 0.000386, -0.001451]
      b: [-0.014885, 0.017609, -0.002287]
      radius: 0.002749
  right_hand_thumb_bend_link:
    fit_config: &id001 {min_capsules: 1, max_capsules: 6, surface_samples: 3000, iterations: 300, learning_rate: 0.001,
      coverage_margin_mm: 0.8, protrusion_margin_mm: 1.2, protrusion_weight: 3.0, grid_spacing_mm: 1.5, target_coverage: 0.965,
      target_protrusion_p95_mm: 2.6, seed: 0}
    stats: {coverage_frac_within_2mm: 0.967, protrusion_p95_mm: 2.2808, protrusion_max_mm: 5.7168, num_primitives: 6.0}
    capsules:
    - a: [0.026261, 0.005135, 0.008025]
      b: [0.022106, 0.008297, -0.004329]
      radius: 0.002219
    - a: [0.029527, -0.008567, 0.005307]
      b: [0.034692, -0.005339, -0.00611]
      radius: 0.002446
    - a: [0.033961, 0.006012, 0.00598]
      b: [0.030116, 0.008832, -0.005211]
      radius: 0.002231
    - a: [0.012069, -0.000254, -0.000425]
      b: [-0.000496, -0.001061, 0.000205]
      radius: 0.009348
    - a: [0.010191, 0.003672, -0.006986]
      b: [0.014917, -0.003734, 0.006859]
      radius: 8.8e-05
    - a: [0.021018, -0.009021, 0.006343]
      b: [0.025968, -0.005214, -0.00832]
      radius: 0.002538
  right_hand_thumb_rota_link1:
    fit_config: {min_capsules: 1, max_capsules: 16, surface_samples: 3000, iterations: 300, learning_rate: 0.001,
      coverage_margin_mm: 0.8, protrusion_margin_mm: 1.6, protrusion_weight: 1.5, grid_spacing_mm: 1.5, target_coverage: 0.96,
      target_protrusion_p95_mm: 2.8, seed: 0}
    stats: {coverage_frac_within_2mm: 0.989, protrusion_p95_mm: 2.7616, protrusion_max_mm: 6.8179, num_primitives: 4.0}
    capsules:
    - a: [0.016534, 0.004996, 0.002004]
      b: [0.039142, 0.004081, 0.002755]
      radius: 0.016494
    - a: [0.012002, -0.009712, -0.003276]
      b: [0.05619, 0.008366, 0.00022]
      radius: 0.00906
    - a: [-0.000309, -0.008587, 0.001052]
      b: [0.041222, -0.009033, 0.010095]
      radius: 0.009298
    - a: [0.038936, -0.01052, -0.003058]
      b: [0.020163, -0.010071, -0.003389]
      radius: 0.010185
  right_hand_thumb_rota_link2:
    fit_config: *id001
    stats: {coverage_frac_within_2mm: 0.976, protrusion_p95_mm: 2.5637, protrusion_max_mm: 6.4672, num_primitives: 5.0}
    capsules:
    - a: [0.039846, 0.000325, 0.002461]
      b: [0.023375, 0.005142, 0.002358]
      radius: 0.011852
    - a: [0.004743, 0.009002, 0.003249]
      b: [0.031506, -0.004722, 0.001615]
      radius: 0.011657
    - a: [0.00077, -0.010425, 0.000359]
      b: [0.01051, -0.001399, 0.00412]
      radius: 0.008321
    - a: [0.013312, 0.009046, 0.007566]
      b: [0.008104, -0.010675, 0.007307]
      radius: 0.00821
    - a: [0.020224, -0.005058, 0.003614]
      b: [0.02046, -0.003388, 0.00073]
      radius: 0.012333
  right_hand_index_bend_link:
    fit_config: *id001
    stats: {coverage_frac_within_2mm: 0.9757, protrusion_p95_mm: 2.5875, protrusion_max_mm: 6.5995, num_primitives: 6.0}
    capsules:
    - a: [0.005997, 0.000314, 0.020872]
      b: [-0.003449, -0.000483, 0.037848]
      radius: 0.003418
    - a: [0.000336, 0.002711, -0.01962]
      b: [0.000327, -0.00361, -0.019179]
      radius: 0.007668
    - a: [0.005509, -0.006213, 0.028461]
      b: [-0.005409, -0.005224, 0.027904]
      radius: 0.004303
    - a: [0.000494, 0.000888, 0.012322]
      b: [-0.000493, -0.0025, 0.013575]
      radius: 0.010013
    - a: [-0.0001, 0.0034, 0.026058]
      b: [0.000181, 0.003073, -0.008512]
      radius: 0.008135
    - a: [4.0e-05, -0.005109, -0.00176]
      b: [0.000126, -0.006601, -0.003295]
      radius: 0.009719
  right_hand_index_rota_link1:
    fit_config: *id001
    stats: {coverage_frac_within_2mm: 0.979, protrusion_p95_mm: 2.071, protrusion_max_mm: 5.8083, num_primitives: 4.0}
    capsules:
    - a: [0.001334, -0.000519, -0.001204]
      b: [-0.000923, -0.007349, -0.040488]
      radius: 0.009444
    - a: [0.000357, -0.007593, -0.037914]
      b: [-2.7e-05, -0.004934, -0.055915]
      radius: 0.007742
    - a: [0.000212, 0.000297, -0.05957]
      b: [-1.9e-05, 0.005341, -0.035225]
      radius: 0.007519
    - a: [6.0e-06, -0.008754, -0.01631]
      b: [-4.1e-05, 0.003504, -0.02149]
      radius: 0.009403
  right_hand_index_rota_link2:
    fit_config: {min_capsules: 1, max_capsules: 10, surface_samples: 3000, iterations: 300, learning_rate: 0.001,
      coverage_margin_mm: 0.8, protrusion_margin_mm: 1.6, protrusion_weight: 1.5, grid_spacing_mm: 1.5, target_coverage: 0.965,
      target_protrusion_p95_mm: 2.5, seed: 0}
    stats: {coverage_frac_within_2mm: 0.997, protrusion_p95_mm: 2.3331, protrusion_max_mm: 6.1717, num_primitives: 6.0}
    capsules:
    - a: [0.008114, 0.001701, -0.013802]
      b: [-0.000234, 6.5e-05, -0.009106]
      radius: 0.00031
    - a: [-0.000151, -0.002472, -0.032496]
      b: [0.000207, -0.000466, -0.001838]
      radius: 0.009763
    - a: [5.7e-05, 0.003016, -0.018895]
      b: [0.000335, 0.000307, -0.032333]
      radius: 0.009121
    - a: [-0.007675, 0.002131, 0.005337]
      b: [0.006349, 0.004756, 0.001246]
      radius: 0.002573
    - a: [-0.005948, 8.0e-05, -0.00038]
      b: [0.007995, -0.005203, 0.003882]
      radius: 0.00166
    - a: [0.007758, 0.005382, 0.003895]
      b: [0.006922, -0.003417, 0.006732]
      radius: 0.001953
  right_hand_mid_link1:
    fit_config: *id001
    stats: {coverage_frac_within_2mm: 0.986, protrusion_p95_mm: 1.8775, protrusion_max_mm: 5.9169, num_primitives: 4.0}
    capsules:
    - a: [0.000431, -0.000559, -0.001634]
      b: [-0.000368, -0.007532, -0.041733]
      radius: 0.009604
    - a: [0.000484, -0.010707, -0.041306]
      b: [-1.7e-05, -0.002484, -0.059138]
      radius: 0.007308
    - a: [0.000327, 0.000997, -0.05922]
      b: [-0.000134, 0.005127, -0.035261]
      radius: 0.007516
    - a: [1.3e-05, -0.00876, -0.016327]
      b: [-2.5e-05, 0.003511, -0.021511]
      radius: 0.009396
  right_hand_mid_link2:
    fit_config: {min_capsules: 1, max_capsules: 10, surface_samples: 3000, iterations: 300, learning_rate: 0.001,
      coverage_margin_mm: 0.8, protrusion_margin_mm: 1.6, protrusion_weight: 1.5, grid_spacing_mm: 1.5, target_coverage: 0.965,
      target_protrusion_p95_mm: 2.5, seed: 0}
    stats: {coverage_frac_within_2mm: 0.997, protrusion_p95_mm: 2.3331, protrusion_max_mm: 6.1717, num_primitives: 6.0}
    capsules:
    - a: [0.008114, 0.001701, -0.013802]
      b: [-0.000234, 6.5e-05, -0.009106]
      radius: 0.00031
    - a: [-0.000151, -0.002472, -0.032496]
      b: [0.000207, -0.000466, -0.001838]
      radius: 0.009763
    - a: [5.7e-05, 0.003016, -0.018895]
      b: [0.000335, 0.000307, -0.032333]
      radius: 0.009121
    - a: [-0.007675, 0.002131, 0.005337]
      b: [0.006349, 0.004756, 0.001246]
      radius: 0.002573
    - a: [-0.005948, 8.0e-05, -0.00038]
      b: [0.007995, -0.005203, 0.003882]
      radius: 0.00166
    - a: [0.007758, 0.005382, 0.003895]
      b: [0.006922, -0.003417, 0.006732]
      radius: 0.001953
  right_hand_ring_link1:
    fit_config: *id001
    stats: {coverage_frac_within_2mm: 0.986, protrusion_p95_mm: 1.8775, protrusion_max_mm: 5.9169, num_primitives: 4.0}
    capsules:
    - a: [0.000431, -0.000559, -0.001634]
      b: [-0.000368, -0.007532, -0.041733]
      radius: 0.009604
    - a: [0.000484, -0.010707, -0.041306]
      b: [-1.7e-05, -0.002484, -0.059138]
      radius: 0.007308
    - a: [0.000327, 0.000997, -0.05922]
      b: [-0.000134, 0.005127, -0.035261]
      radius: 0.007516
    - a: [1.3e-05, -0.00876, -0.016327]
      b: [-2.5e-05, 0.003511, -0.021511]
      radius: 0.009396
  right_hand_ring_link2:
    fit_config: {min_capsules: 1, max_capsules: 10, surface_samples: 3000, iterations: 300, learning_rate: 0.001,
      coverage_margin_mm: 0.8, protrusion_margin_mm: 1.6, protrusion_weight: 1.5, grid_spacing_mm: 1.5, target_coverage: 0.965,
      target_protrusion_p95_mm: 2.5, seed: 0}
    stats: {coverage_frac_within_2mm: 0.997, protrusion_p95_mm: 2.3331, protrusion_max_mm: 6.1717, num_primitives: 6.0}
    capsules:
    - a: [0.008114, 0.001701, -0.013802]
      b: [-0.000234, 6.5e-05, -0.009106]
      radius: 0.00031
    - a: [-0.000151, -0.002472, -0.032496]
      b: [0.000207, -0.000466, -0.001838]
      radius: 0.009763
    - a: [5.7e-05, 0.003016, -0.018895]
      b: [0.000335, 0.000307, -0.032333]
      radius: 0.009121
    - a: [-0.007675, 0.002131, 0.005337]
      b: [0.006349, 0.004756, 0.001246]
      radius: 0.002573
    - a: [-0.005948, 8.0e-05, -0.00038]
      b: [0.007995, -0.005203, 0.003882]
      radius: 0.00166
    - a: [0.007758, 0.005382, 0.003895]
      b: [0.006922, -0.003417, 0.006732]
      radius: 0.001953
  right_hand_pinky_link1:
    fit_config: *id001
    stats: {coverage_frac_within_2mm: 0.986, protrusion_p95_mm: 1.8775, protrusion_max_mm: 5.9169, num_primitives: 4.0}
    capsules:
    - a: [0.000431, -0.000559, -0.001634]
      b: [-0.000368, -0.007532, -0.041733]
      radius: 0.009604
    - a: [0.000484, -0.010707, -0.041306]
      b: [-1.7e-05, -0.002484, -0.059138]
      radius: 0.007308
    - a: [0.000327, 0.000997, -0.05922]
      b: [-0.000134, 0.005127, -0.035261]
      radius: 0.007516
    - a: [1.3e-05, -0.00876, -0.016327]
      b: [-2.5e-05, 0.003511, -0.021511]
      radius: 0.009396
  right_hand_pinky_link2:
    fit_config: {min_capsules: 1, max_capsules: 10, surface_samples: 3000, iterations: 300, learning_rate: 0.001,
      coverage_margin_mm: 0.8, protrusion_margin_mm: 1.6, protrusion_weight: 1.5, grid_spacing_mm: 1.5, target_coverage: 0.965,
      target_protrusion_p95_mm: 2.5, seed: 0}
    stats: {coverage_frac_within_2mm: 0.997, protrusion_p95_mm: 2.3331, protrusion_max_mm: 6.1717, num_primitives: 6.0}
    capsules:
    - a: [0.008114, 0.001701, -0.013802]
      b: [-0.000234, 6.5e-05, -0.009106]
      radius: 0.00031
    - a: [-0.000151, -0.002472, -0.032496]
      b: [0.000207, -0.000466, -0.001838]
      radius: 0.009763
    - a: [5.7e-05, 0.003016, -0.018895]
      b: [0.000335, 0.000307, -0.032333]
      radius: 0.009121
    - a: [-0.007675, 0.002131, 0.005337]
      b: [0.006349, 0.004756, 0.001246]
      radius: 0.002573
    - a: [-0.005948, 8.0e-05, -0.00038]
      b: [0.007995, -0.005203, 0.003882]
      radius: 0.00166
    - a: [0.007758, 0.005382, 0.003895]
      b: [0.006922, -0.003417, 0.006732]
      radius: 0.001953
