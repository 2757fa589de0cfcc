#ifndef pfem_rheology_h
#define pfem_rheology_h

#include <pfem/parameters.h>

#include <memory>
#include <string>

namespace PFEM
{
  /**
   * What a constitutive law may depend on at a point: the effective strain
   * rate eps_dot = sqrt(2/3) |d'|, the pressure p = -tr(sigma)/3 (positive in
   * compression) and the state a particle carries.
   */
  struct RheologyInput
  {
    double strain_rate        = 0.;
    double pressure           = 0.;
    double accumulated_strain = 0.;
  };

  /**
   * The apparent viscosity and its derivatives, which a Newton linearisation
   * needs: sigma' = 2 mu(eps_dot, p) d'.
   */
  struct ViscosityResponse
  {
    double viscosity                = 0.;
    double d_viscosity_d_strain_rate = 0.;
    double d_viscosity_d_pressure    = 0.;
  };

  /**
   * Interface of a constitutive law in the "flow formulation": the material
   * is a (generally non-Newtonian) fluid with apparent viscosity mu. A new law
   * derives from this class and is registered in create_rheology(); it
   * needs evaluate() only (evaluate_at_pressures() loops over it unless a
   * law has a faster way).
   */
  class Rheology
  {
  public:
    virtual ~Rheology() = default;

    virtual ViscosityResponse
    evaluate(const RheologyInput &input) const = 0;

    /// evaluate() at n_points pressures with the strain rate and state of
    /// `input` (its pressure is ignored): the quadrature points of a cell
    /// whose strain rate is constant, as on P1 cells.
    virtual void
    evaluate_at_pressures(const RheologyInput &input,
                          const double        *pressures,
                          const unsigned int   n_points,
                          ViscosityResponse   *responses) const;

    /// True if mu depends on neither strain rate nor pressure (one solve).
    virtual bool
    is_linear() const
    {
      return false;
    }

    virtual std::string
    name() const = 0;

    /// The friction coefficient of the law at a point (b1, or mu(I)), for
    /// output; 0 for laws without one.
    virtual double
    friction_coefficient(const RheologyInput &) const
    {
      return 0.;
    }

    /// True if the law reads RheologyInput::accumulated_strain; the step
    /// program then integrates it on the particles (else it does not pay
    /// for it).
    virtual bool
    uses_accumulated_strain() const
    {
      return false;
    }
  };

  /// A Newtonian fluid: constant viscosity.
  class NewtonianRheology : public Rheology
  {
  public:
    explicit NewtonianRheology(const double viscosity);

    ViscosityResponse
    evaluate(const RheologyInput &input) const override;

    bool
    is_linear() const override
    {
      return true;
    }

    std::string
    name() const override
    {
      return "newtonian";
    }

  private:
    const double viscosity;
  };

  /**
   * How a visco-plastic law treats eps_dot -> 0, where mu = Y / (3 eps_dot)
   * is infinite (Material/Viscosity regularisation).
   */
  struct Regularisation
  {
    enum class Type
    {
      minimum_strain_rate, ///< eps_dot -> sqrt(eps_dot^2 + eps_min^2)
      viscosity_cap,       ///< mu -> min(mu, mu_max)
      papanastasiou        ///< Y -> Y (1 - exp(-m eps_dot))
    } type = Type::minimum_strain_rate;
    double min_strain_rate = 1e-3;
    double max_viscosity   = 1e6;
    double exponent        = 1e3;
  };

  /**
   * A visco-plastic law written as
   *
   *   mu = mu_v + Y(eps_dot, p, eps_s) / (3 eps_dot),
   *
   * with Y the strength (sqrt(3/2)|s| at yield) and mu_v a viscous part.
   * Derived laws give Y and its derivatives; this class applies the
   * regularisation and the chain rule.
   */
  class ViscoplasticRheology : public Rheology
  {
  public:
    explicit ViscoplasticRheology(const Regularisation &regularisation);

    ViscosityResponse
    evaluate(const RheologyInput &input) const override;

    /// The regularisation's factor of 1/(3 eps_dot) once for all points.
    void
    evaluate_at_pressures(const RheologyInput &input,
                          const double        *pressures,
                          const unsigned int   n_points,
                          ViscosityResponse   *responses) const override;

  protected:
    struct Strength
    {
      double value              = 0.; ///< Y [Pa]
      double d_d_strain_rate    = 0.;
      double d_d_pressure       = 0.;
    };

    virtual Strength
    strength(const RheologyInput &input) const = 0;

    /// The rate-independent part mu_v (0 for frictional laws).
    virtual double
    viscous_part() const
    {
      return 0.;
    }

  private:
    const Regularisation regularisation;

    /// g(eps_dot) in mu = mu_v + Y g and its derivative, for the
    /// regularisations that do not depend on Y (not the viscosity cap).
    void
    inverse_rate_factor(const double rate, double &g, double &dg) const;

    /// mu_v + Y g and its derivatives, or the cap where mu exceeds it.
    ViscosityResponse
    response(const double rate, const double mu_v, const Strength &y, double g, double dg) const;
  };

  /// Drucker-Prager flow formulation: Y = b2 + b1 max(p, 0).
  class FlowFormulationRheology : public ViscoplasticRheology
  {
  public:
    FlowFormulationRheology(const double          b1,
                            const double          b2,
                            const Regularisation &regularisation);
    std::string
    name() const override
    {
      return "flow formulation";
    }

    double
    friction_coefficient(const RheologyInput &) const override
    {
      return b1;
    }

  protected:
    Strength
    strength(const RheologyInput &input) const override;

  private:
    const double b1, b2;
  };

  /**
   * Strain-rate dependent residual strength: Y = b2 + b1(eps_dot, eps_s) p,
   * b1 = mu_l + (mu_u - mu_l) / (1 + eps_dot_star / eps_dot) + beta(eps_s),
   * beta = beta_star (eps_s / eps_s_star) exp(1 - eps_s / eps_s_star) if on.
   */
  class StrainRateDependentRheology : public ViscoplasticRheology
  {
  public:
    StrainRateDependentRheology(const Parameters::Material &material,
                                const Regularisation       &regularisation);
    std::string
    name() const override
    {
      return "strain-rate dependent";
    }

    /// b1 at a strain rate and accumulated strain.
    double
    friction(const double strain_rate, const double accumulated_strain) const;

    double
    friction_coefficient(const RheologyInput &input) const override
    {
      return friction(input.strain_rate, input.accumulated_strain);
    }

    bool
    uses_accumulated_strain() const override
    {
      return dilatancy;
    }

  protected:
    Strength
    strength(const RheologyInput &input) const override;

  private:
    const double mu_lower, mu_upper, eps_dot_star, b2;
    const bool   dilatancy;
    const double beta_star, eps_s_star;
  };

  /**
   * mu(I) (Jop, Forterre, Pouliquen 2006): |tau| = mu(I) p with
   * mu(I) = mu_s + (mu_2 - mu_s) / (I0/I + 1), I = gamma_dot d / sqrt(p/rho_s),
   * gamma_dot = sqrt(3) eps_dot; hence Y = sqrt(3) mu(I) p.
   */
  class MuIRheology : public ViscoplasticRheology
  {
  public:
    MuIRheology(const Parameters::Material &material,
                const Regularisation       &regularisation);
    std::string
    name() const override
    {
      return "mu(I)";
    }

    double
    friction_coefficient(const RheologyInput &input) const override;

  protected:
    Strength
    strength(const RheologyInput &input) const override;

  private:
    /// mu(I) at an inertial number I.
    double
    friction(const double I) const;

    const double mu_s, mu_2, i0, d, rho_s;
  };

  /// Bingham: |tau| = tau_y + mu_p gamma_dot, i.e. Y = sqrt(3) tau_y.
  class BinghamRheology : public ViscoplasticRheology
  {
  public:
    BinghamRheology(const double          plastic_viscosity,
                    const double          yield_stress,
                    const Regularisation &regularisation);
    std::string
    name() const override
    {
      return "bingham";
    }

  protected:
    Strength
    strength(const RheologyInput &input) const override;
    double
    viscous_part() const override
    {
      return plastic_viscosity;
    }

  private:
    const double plastic_viscosity, yield_stress;
  };

  /// The regularisation given in the parameters.
  Regularisation
  make_regularisation(const Parameters::Material &material);

  /// Create the law named in Material/Rheology.
  std::unique_ptr<Rheology>
  create_rheology(const Parameters::Material &material);
} // namespace PFEM

#endif
