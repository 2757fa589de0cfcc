// Each constitutive law at points with a known answer: analytic values, the
// limits eps_dot -> 0 and eps_dot -> infinity, tension (p < 0), the three
// regularisations, and the derivatives that a Newton step would use (checked
// against central differences).

#include <pfem/parameters.h>
#include <pfem/rheology.h>

#include "tests.h"

#include <cmath>

using namespace PFEM;

namespace
{
  /// Relative difference, safe for zero.
  double
  relative(const double a, const double b)
  {
    return std::abs(a - b) / std::max({std::abs(a), std::abs(b), 1e-300});
  }

  void
  expect(const std::string &what, const double value, const double expected, const double tol)
  {
    deallog << what << ": " << value << " (expected " << expected
            << "): " << PFEMTests::check(relative(value, expected) <= tol) << std::endl;
  }

  /// Analytic derivatives against central differences at (rate, p).
  void
  check_derivatives(const std::string &name, const Rheology &law, const double rate, const double p)
  {
    const RheologyInput     input{rate, p, 0.};
    const ViscosityResponse r     = law.evaluate(input);
    const double            de    = 1e-6 * rate;
    const double            dp    = 1e-6 * std::abs(p);
    const double            fd_rate =
      (law.evaluate({rate + de, p, 0.}).viscosity - law.evaluate({rate - de, p, 0.}).viscosity) /
      (2 * de);
    const double fd_p =
      (law.evaluate({rate, p + dp, 0.}).viscosity - law.evaluate({rate, p - dp, 0.}).viscosity) /
      (2 * dp);
    deallog << name << ": d mu/d eps_dot and d mu/d p match central differences: "
            << PFEMTests::check(relative(r.d_viscosity_d_strain_rate, fd_rate) < 1e-5 &&
                                (std::abs(fd_p) < 1e-300 ?
                                   r.d_viscosity_d_pressure == 0. :
                                   relative(r.d_viscosity_d_pressure, fd_p) < 1e-5))
            << std::endl;
  }

  Parameters::Material
  default_material()
  {
    ParameterHandler prm;
    Parameters::declare(prm);
    prm.parse_input_from_string("");
    Parameters parameters;
    parameters.parse(prm);
    return parameters.material;
  }
} // namespace


int
main(int argc, char **argv)
{
  Utilities::MPI::MPI_InitFinalize mpi(argc, argv, 1);
  PFEMTests::LogToOutput           log(8);

  Regularisation tiny; // minimum strain rate 1e-12: the raw law
  tiny.min_strain_rate = 1e-12;

  // Newtonian: constant and linear.
  {
    const NewtonianRheology water(1e-3);
    deallog << "newtonian: mu = " << water.evaluate({5., 100., 0.}).viscosity
            << ", linear: " << PFEMTests::check(water.is_linear()) << std::endl;
  }

  // Flow formulation, KCl constants: mu = (b2 + b1 p) / (3 eps_dot).
  {
    const double                  b1 = 1.13, b2 = 1e-6, p = 1000.;
    const FlowFormulationRheology raw(b1, b2, tiny);
    expect("flow formulation, mu(10 1/s, 1000 Pa)",
           raw.evaluate({10., p, 0.}).viscosity, (b2 + b1 * p) / 30., 1e-10);
    expect("flow formulation, p < 0 gives the cohesion only",
           raw.evaluate({10., -500., 0.}).viscosity, b2 / 30., 1e-10);
    expect("flow formulation, eps_dot -> infinity: mu eps_dot -> Y/3",
           raw.evaluate({1e8, p, 0.}).viscosity * 1e8, (b2 + b1 * p) / 3., 1e-10);

    Regularisation minimum;
    minimum.min_strain_rate = 1e-3;
    const FlowFormulationRheology soft(b1, b2, minimum);
    expect("minimum strain rate, eps_dot = 0: mu = Y/(3 eps_min)",
           soft.evaluate({0., p, 0.}).viscosity, (b2 + b1 * p) / 3e-3, 1e-10);
    expect("minimum strain rate, eps_dot = 10: as the raw law",
           soft.evaluate({10., p, 0.}).viscosity, raw.evaluate({10., p, 0.}).viscosity, 1e-8);

    Regularisation cap;
    cap.type          = Regularisation::Type::viscosity_cap;
    cap.max_viscosity = 1e5;
    const FlowFormulationRheology capped(b1, b2, cap);
    expect("viscosity cap, eps_dot = 0: mu = mu_max", capped.evaluate({0., p, 0.}).viscosity,
           1e5, 1e-12);
    expect("viscosity cap, eps_dot = 10: as the raw law",
           capped.evaluate({10., p, 0.}).viscosity, raw.evaluate({10., p, 0.}).viscosity, 1e-12);

    Regularisation papanastasiou;
    papanastasiou.type     = Regularisation::Type::papanastasiou;
    papanastasiou.exponent = 1e3;
    const FlowFormulationRheology smooth(b1, b2, papanastasiou);
    expect("Papanastasiou, eps_dot = 0: mu = Y m / 3", smooth.evaluate({0., p, 0.}).viscosity,
           (b2 + b1 * p) * 1e3 / 3., 1e-12);
    expect("Papanastasiou, eps_dot = 10: as the raw law",
           smooth.evaluate({10., p, 0.}).viscosity, raw.evaluate({10., p, 0.}).viscosity, 1e-8);

    check_derivatives("flow formulation, minimum strain rate", soft, 0.5, p);
    check_derivatives("flow formulation, Papanastasiou", smooth, 0.5, p);
    check_derivatives("flow formulation, cap (inactive)", capped, 10., p);
  }

  // Strain-rate dependent friction, KCl: mu_l = 1.13, mu_u = 0.9 mu_l,
  // eps* = 25 1/s. b1 is the mobilised friction 3 mu eps_dot / p.
  {
    Parameters::Material m = default_material();
    m.mu_lower     = 1.13;
    m.mu_upper     = 0.9 * 1.13;
    m.eps_dot_star = 25.;
    m.cohesion_b2  = 0.;
    const StrainRateDependentRheology law(m, tiny);
    const double                      p        = 2000.;
    auto                              mobilised = [&](const double rate) {
      return 3. * law.evaluate({rate, p, 0.}).viscosity * rate / p;
    };
    expect("strain-rate dependent, eps_dot -> 0: b1 -> mu_l", mobilised(1e-6), m.mu_lower, 1e-6);
    expect("strain-rate dependent, eps_dot = eps*: b1 = (mu_l + mu_u)/2", mobilised(25.),
           0.5 * (m.mu_lower + m.mu_upper), 1e-10);
    expect("strain-rate dependent, eps_dot -> infinity: b1 -> mu_u", mobilised(1e9),
           m.mu_upper, 1e-6);
    expect("strain-rate dependent, p < 0: mu = 0", law.evaluate({10., -100., 0.}).viscosity + 1.,
           1., 1e-15);
    check_derivatives("strain-rate dependent", law, 7., p);

    m.dilatancy  = true;
    m.beta_star  = 0.2;
    m.eps_s_star = 0.5;
    const StrainRateDependentRheology dilatant(m, tiny);
    expect("dilatancy, eps_s = eps_s*: b1 = mu_l + beta*", dilatant.friction(0., 0.5),
           m.mu_lower + 0.2, 1e-12);
    expect("dilatancy, eps_s = 0: no contribution", dilatant.friction(0., 0.), m.mu_lower, 1e-12);
  }

  // mu(I), glass beads of Jop et al.: at I = I0, mu = (mu_s + mu_2)/2.
  {
    Parameters::Material m = default_material();
    m.mu_i_static          = 0.38;
    m.mu_i_limit           = 0.64;
    m.mu_i_i0              = 0.279;
    m.grain_diameter       = 5e-4;
    m.grain_density        = 2500.;
    const MuIRheology law(m, tiny);
    const double      p          = 500.;
    const double      gamma_dot  = m.mu_i_i0 * std::sqrt(p / m.grain_density) / m.grain_diameter;
    const double      rate       = gamma_dot / std::sqrt(3.);
    const double      tau        = law.evaluate({rate, p, 0.}).viscosity * gamma_dot;
    expect("mu(I) at I = I0: |tau|/p = (mu_s + mu_2)/2", tau / p, 0.5 * (0.38 + 0.64), 1e-10);
    const double slow = 1e-9;
    expect("mu(I), I -> 0: |tau|/p -> mu_s",
           law.evaluate({slow, p, 0.}).viscosity * std::sqrt(3.) * slow / p, 0.38, 1e-6);
    expect("mu(I), p < 0: mu = 0", law.evaluate({rate, -1., 0.}).viscosity + 1., 1., 1e-15);
    check_derivatives("mu(I)", law, rate, p);
  }

  // Bingham: |tau| = tau_y + mu_p gamma_dot.
  {
    const BinghamRheology law(0.1, 10., tiny);
    const double          rate = 4.;
    const double          gamma_dot = std::sqrt(3.) * rate;
    expect("bingham, |tau| = tau_y + mu_p gamma_dot",
           law.evaluate({rate, 0., 0.}).viscosity * gamma_dot, 10. + 0.1 * gamma_dot, 1e-10);
    expect("bingham, eps_dot -> infinity: mu -> mu_p", law.evaluate({1e12, 0., 0.}).viscosity,
           0.1, 1e-9);
    check_derivatives("bingham", law, rate, 100.);
  }

  // evaluate_at_pressures(), which the P1-P1 assembly calls once per cell,
  // gives what evaluate() gives at each pressure, to the bit: every law,
  // every regularisation (the cap both reached and not), tension, and
  // eps_dot = 0.
  {
    Parameters::Material m = default_material();
    m.max_viscosity        = 1e4;
    m.dilatancy            = true;
    for (const std::string regularisation :
         {"minimum strain rate", "viscosity cap", "Papanastasiou"})
      for (const std::string name :
           {"newtonian", "flow formulation", "strain-rate dependent", "mu(I)", "bingham"})
        {
          m.rheology       = name;
          m.regularisation = regularisation;
          const auto   law         = create_rheology(m);
          const double pressures[] = {-50., 0., 30., 2e3, 1e5};
          bool         same        = true;
          for (const double rate : {0., 1e-9, 1e-3, 2., 300.})
            {
              const RheologyInput input{rate, 0., 0.4};
              ViscosityResponse   batch[5];
              law->evaluate_at_pressures(input, pressures, 5, batch);
              for (unsigned int q = 0; q < 5; ++q)
                {
                  const ViscosityResponse one = law->evaluate({rate, pressures[q], 0.4});
                  same &= batch[q].viscosity == one.viscosity &&
                          batch[q].d_viscosity_d_strain_rate == one.d_viscosity_d_strain_rate &&
                          batch[q].d_viscosity_d_pressure == one.d_viscosity_d_pressure;
                }
            }
          deallog << name << ", " << regularisation
                  << ": evaluate_at_pressures() = evaluate() at each pressure: "
                  << PFEMTests::check(same) << std::endl;
        }
  }

  // Every law can be created by its name in the parameter file.
  {
    Parameters::Material m = default_material();
    for (const std::string name :
         {"newtonian", "flow formulation", "strain-rate dependent", "mu(I)", "bingham"})
      {
        m.rheology = name;
        deallog << "create_rheology(\"" << name << "\"): " << create_rheology(m)->name()
                << std::endl;
      }
  }
}
