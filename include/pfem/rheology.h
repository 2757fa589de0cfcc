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
   * derives from this class and is registered in create_rheology(); the flow
   * solver only ever calls evaluate().
   */
  class Rheology
  {
  public:
    virtual ~Rheology() = default;

    virtual ViscosityResponse
    evaluate(const RheologyInput &input) const = 0;

    /// True if mu depends on neither strain rate nor pressure (one solve).
    virtual bool
    is_linear() const
    {
      return false;
    }

    virtual std::string
    name() const = 0;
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

  /// Create the law named in Material/Rheology.
  std::unique_ptr<Rheology>
  create_rheology(const Parameters::Material &material);
} // namespace PFEM

#endif
