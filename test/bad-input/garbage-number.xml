<ParameterList name="FracH2">
  <ParameterList name="Discretization">
    <Parameter name="Nx" type="int" value="12abc"/>
  </ParameterList>
</ParameterList>
