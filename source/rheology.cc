#include <pfem/rheology.h>

#include <algorithm>
#include <cmath>
#include <functional>
#include <map>

namespace PFEM
{
  NewtonianRheology::NewtonianRheology(const double viscosity)
    : viscosity(viscosity)
  {}



  void
  Rheology::evaluate_at_pressures(const RheologyInput &input,
                                  const double        *pressures,
                                  const unsigned int   n_points,
                                  ViscosityResponse   *responses) const
  {
    RheologyInput point = input;
    for (unsigned int q = 0; q < n_points; ++q)
      {
        point.pressure = pressures[q];
        responses[q]   = evaluate(point);
      }
  }



  ViscosityResponse
  NewtonianRheology::evaluate(const RheologyInput &) const
  {
    ViscosityResponse response;
    response.viscosity = viscosity;
    return response;
  }



  // @sect3{Visco-plastic laws and their regularisation}

  ViscoplasticRheology::ViscoplasticRheology(const Regularisation &regularisation)
    : regularisation(regularisation)
  {}



  ViscosityResponse
  ViscoplasticRheology::evaluate(const RheologyInput &input) const
  {
    const double rate = std::max(input.strain_rate, 0.);
    double       g = 0., dg = 0.;
    inverse_rate_factor(rate, g, dg);
    return response(rate, viscous_part(), strength(input), g, dg);
  }



  void
  ViscoplasticRheology::evaluate_at_pressures(const RheologyInput &input,
                                              const double        *pressures,
                                              const unsigned int   n_points,
                                              ViscosityResponse   *responses) const
  {
    const double rate = std::max(input.strain_rate, 0.);
    const double mu_v = viscous_part();
    double       g = 0., dg = 0.;
    inverse_rate_factor(rate, g, dg);
    RheologyInput point = input;
    for (unsigned int q = 0; q < n_points; ++q)
      {
        point.pressure = pressures[q];
        responses[q]   = response(rate, mu_v, strength(point), g, dg);
      }
  }



  // mu = mu_v + Y g(eps_dot): g = 1/(3 eps_dot), regularised.
  void
  ViscoplasticRheology::inverse_rate_factor(const double rate, double &g, double &dg) const
  {
    switch (regularisation.type)
      {
        case Regularisation::Type::minimum_strain_rate:
          {
            const double r2 = rate * rate + std::pow(regularisation.min_strain_rate, 2);
            g               = 1. / (3. * std::sqrt(r2));
            dg              = -rate / (3. * r2 * std::sqrt(r2));
            break;
          }
        case Regularisation::Type::papanastasiou:
          {
            const double m = regularisation.exponent;
            if (m * rate < 1e-6) // series: (1 - e^-x)/x = 1 - x/2 + ...
              {
                g  = m / 3. * (1. - 0.5 * m * rate);
                dg = -m * m / 6.;
              }
            else
              {
                const double decay = std::exp(-m * rate);
                g                  = (1. - decay) / (3. * rate);
                dg = (m * rate * decay - (1. - decay)) / (3. * rate * rate);
              }
            break;
          }
        case Regularisation::Type::viscosity_cap:
          if (rate > 0.)
            {
              g  = 1. / (3. * rate);
              dg = -1. / (3. * rate * rate);
            }
          break;
      }
  }



  ViscosityResponse
  ViscoplasticRheology::response(const double    rate,
                                 const double    mu_v,
                                 const Strength &y,
                                 const double    g,
                                 const double    dg) const
  {
    if (regularisation.type == Regularisation::Type::viscosity_cap)
      {
        const double cap = regularisation.max_viscosity;
        if (rate == 0. || mu_v + y.value / (3. * rate) >= cap)
          return {cap, 0., 0.};
      }
    ViscosityResponse result;
    result.viscosity                 = mu_v + y.value * g;
    result.d_viscosity_d_strain_rate = y.d_d_strain_rate * g + y.value * dg;
    result.d_viscosity_d_pressure    = y.d_d_pressure * g;
    return result;
  }



  FlowFormulationRheology::FlowFormulationRheology(const double          b1,
                                                   const double          b2,
                                                   const Regularisation &regularisation)
    : ViscoplasticRheology(regularisation)
    , b1(b1)
    , b2(b2)
  {}



  // Tension (p < 0, near the free surface) gives no frictional strength.
  ViscoplasticRheology::Strength
  FlowFormulationRheology::strength(const RheologyInput &input) const
  {
    const bool compressed = input.pressure > 0.;
    return {b2 + b1 * std::max(input.pressure, 0.), 0., compressed ? b1 : 0.};
  }



  StrainRateDependentRheology::StrainRateDependentRheology(
    const Parameters::Material &material,
    const Regularisation       &regularisation)
    : ViscoplasticRheology(regularisation)
    , mu_lower(material.mu_lower)
    , mu_upper(material.mu_upper)
    , eps_dot_star(material.eps_dot_star)
    , b2(material.cohesion_b2)
    , dilatancy(material.dilatancy)
    , beta_star(material.beta_star)
    , eps_s_star(material.eps_s_star)
  {}



  // (mu_u - mu_l)/(1 + eps*/eps_dot) written as (mu_u - mu_l) eps_dot /
  // (eps_dot + eps*), which is also right at eps_dot = 0.
  double
  StrainRateDependentRheology::friction(const double strain_rate,
                                        const double accumulated_strain) const
  {
    const double rate = std::max(strain_rate, 0.);
    double       b1   = mu_lower + (mu_upper - mu_lower) * rate / (rate + eps_dot_star);
    if (dilatancy)
      {
        const double x = accumulated_strain / eps_s_star;
        b1 += beta_star * x * std::exp(1. - x);
      }
    return b1;
  }



  ViscoplasticRheology::Strength
  StrainRateDependentRheology::strength(const RheologyInput &input) const
  {
    const double p    = std::max(input.pressure, 0.);
    const double rate = std::max(input.strain_rate, 0.);
    const double b1   = friction(rate, input.accumulated_strain);
    const double db1  = (mu_upper - mu_lower) * eps_dot_star / std::pow(rate + eps_dot_star, 2);
    return {b2 + b1 * p, db1 * p, input.pressure > 0. ? b1 : 0.};
  }



  MuIRheology::MuIRheology(const Parameters::Material &material,
                           const Regularisation       &regularisation)
    : ViscoplasticRheology(regularisation)
    , mu_s(material.mu_i_static)
    , mu_2(material.mu_i_limit)
    , i0(material.mu_i_i0)
    , d(material.grain_diameter)
    , rho_s(material.grain_density)
  {}



  ViscoplasticRheology::Strength
  MuIRheology::strength(const RheologyInput &input) const
  {
    const double p = input.pressure;
    if (p <= 0.)
      return {};
    const double rate   = std::max(input.strain_rate, 0.);
    const double dI_de  = std::sqrt(3.) * d * std::sqrt(rho_s / p);
    const double I      = dI_de * rate;
    const double mu     = friction(I);
    const double dmu_dI = (mu_2 - mu_s) * i0 / std::pow(I + i0, 2);
    const double dI_dp  = -0.5 * I / p;
    return {std::sqrt(3.) * mu * p,
            std::sqrt(3.) * p * dmu_dI * dI_de,
            std::sqrt(3.) * (mu + p * dmu_dI * dI_dp)};
  }



  double
  MuIRheology::friction(const double I) const
  {
    return mu_s + (mu_2 - mu_s) * I / (I + i0);
  }



  double
  MuIRheology::friction_coefficient(const RheologyInput &input) const
  {
    if (input.pressure <= 0.)
      return mu_s;
    return friction(std::sqrt(3.) * d * std::sqrt(rho_s / input.pressure) *
                    std::max(input.strain_rate, 0.));
  }



  BinghamRheology::BinghamRheology(const double          plastic_viscosity,
                                   const double          yield_stress,
                                   const Regularisation &regularisation)
    : ViscoplasticRheology(regularisation)
    , plastic_viscosity(plastic_viscosity)
    , yield_stress(yield_stress)
  {}



  ViscoplasticRheology::Strength
  BinghamRheology::strength(const RheologyInput &) const
  {
    return {std::sqrt(3.) * yield_stress, 0., 0.};
  }



  Regularisation
  make_regularisation(const Parameters::Material &material)
  {
    Regularisation r;
    r.type = material.regularisation == "viscosity cap" ?
               Regularisation::Type::viscosity_cap :
             material.regularisation == "Papanastasiou" ?
               Regularisation::Type::papanastasiou :
               Regularisation::Type::minimum_strain_rate;
    r.min_strain_rate = material.min_strain_rate;
    r.max_viscosity   = material.max_viscosity;
    r.exponent        = material.papanastasiou_exponent;
    return r;
  }



  namespace
  {
    using RheologyFactory =
      std::function<std::unique_ptr<Rheology>(const Parameters::Material &)>;

    /// Every law the input file may name, with how to build it. A new law
    /// adds one entry here.
    const std::map<std::string, RheologyFactory> &
    rheology_registry()
    {
      static const std::map<std::string, RheologyFactory> registry = {
        {"newtonian",
         [](const Parameters::Material &m) -> std::unique_ptr<Rheology> {
           return std::make_unique<NewtonianRheology>(m.newtonian_viscosity);
         }},
        {"flow formulation",
         [](const Parameters::Material &m) -> std::unique_ptr<Rheology> {
           return std::make_unique<FlowFormulationRheology>(m.friction_b1,
                                                            m.cohesion_b2,
                                                            make_regularisation(m));
         }},
        {"strain-rate dependent",
         [](const Parameters::Material &m) -> std::unique_ptr<Rheology> {
           return std::make_unique<StrainRateDependentRheology>(m, make_regularisation(m));
         }},
        {"mu(I)",
         [](const Parameters::Material &m) -> std::unique_ptr<Rheology> {
           return std::make_unique<MuIRheology>(m, make_regularisation(m));
         }},
        {"bingham",
         [](const Parameters::Material &m) -> std::unique_ptr<Rheology> {
           return std::make_unique<BinghamRheology>(m.bingham_viscosity,
                                                    m.bingham_yield_stress,
                                                    make_regularisation(m));
         }}};
      return registry;
    }



    std::string
    allowed_rheology_names()
    {
      std::string names;
      for (const auto &entry : rheology_registry())
        names += (names.empty() ? "" : ", ") + entry.first;
      return names;
    }
  } // namespace



  std::unique_ptr<Rheology>
  create_rheology(const Parameters::Material &material)
  {
    const auto &registry = rheology_registry();
    const auto  law      = registry.find(material.rheology);
    if (law == registry.end())
      throw InputError("Material/Rheology: unknown law '" + material.rheology +
                       "'; allowed: " + allowed_rheology_names());
    return law->second(material);
  }
} // namespace PFEM
