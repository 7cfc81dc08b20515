<!-- The paper's §5.1 Case 1: initial condition G_alpha(x, 0.5), integrate dU/dt = A U to
     tf = 1.5 on [-D, D]^2 with D = 4 tf^(1/alpha) R_alpha, report the L1 error (21) over
     [-5, 5]^2.  Nx = 81: compare with reference/case1_dense_reference.csv. -->
<ParameterList name="FracH2">
  <Parameter name="Problem" type="string" value="Case 1 transient"/>
  <ParameterList name="Discretization">
    <Parameter name="Alpha" type="double" value="1.5"/>
    <Parameter name="Nx" type="int" value="81"/>
  </ParameterList>
  <ParameterList name="Operator">
    <Parameter name="Type" type="string" value="Dense"/>
  </ParameterList>
  <ParameterList name="Case 1">
    <Parameter name="Initial time" type="double" value="0.5"/>
    <Parameter name="Final time" type="double" value="1.5"/>
    <Parameter name="Integrator" type="string" value="RK4"/>
    <Parameter name="Time step" type="double" value="0.01"/>
    <Parameter name="Error box half-width" type="double" value="5.0"/>
  </ParameterList>
  <ParameterList name="Output">
    <Parameter name="Summary file" type="string" value="case1-summary.json"/>
    <Parameter name="Profile file" type="string" value="case1-profile.csv"/>
    <Parameter name="VTK file" type="string" value="case1-field.vtk"/>
    <Parameter name="PNG file" type="string" value="case1-field.png"/>
  </ParameterList>
</ParameterList>
